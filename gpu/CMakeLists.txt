# optional CUDA contact offload (issue 4): not yet built
