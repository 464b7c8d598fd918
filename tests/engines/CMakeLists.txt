segforce_yade_test(layer_restoring_force test_layer_restoring_force.py LABELS engines LAUNCHER_ARGS -j 3) # 3 threads: ThreadCount
segforce_yade_test(velocity_stabilizer test_stabilizer.py LABELS engines)
segforce_yade_test(engine_attributes test_attributes.py LABELS engines)
segforce_yade_test(engine_checkpoint test_checkpoint.py LABELS engines)
segforce_yade_test(smooth_wall test_smooth_wall.py LABELS engines)
