import yade.wrapper as w
print("LRF" , hasattr(w, "LayerRestoringForce"), "VPS", hasattr(w, "VelocityProfileStabilizer"))
e = LayerRestoringForce(k=50)
print(e, e.dict())
