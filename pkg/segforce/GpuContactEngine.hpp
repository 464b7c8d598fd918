// GpuContactEngine: the sphere contacts of a scene computed by segforce's contact offload (gpu/README.md), on
// the GPU (CUDA) or on the CPU, in place of YADE's collider and InteractionLoop.
//
// The physics is YADE's own for the flows' configuration: Ig2_Sphere_Sphere_ScGeom +
// Ip2_ViscElMat_ViscElMat_ViscElPhys + Law2_ScGeom_ViscElPhys_Basic (linear spring-dashpot from tc, en, et,
// Coulomb friction tan(frictionAngle) on an elastic tangential force kept per contact and rotated with
// the normal), reproduced operation by operation, so that forces agree with InteractionLoop's to rounding.
// Every sphere of the scene takes part (dynamic ones, fixed ones, clump members: rough walls); members of
// one clump never touch each other; forces and torques go to YADE's force container (clump members'
// to the members, which NewtonIntegrator sums onto their clump). Besides, up to 8 z-planes (smooth or
// frictional walls) whose positions and velocities come from a body each step (or are fixed), with the
// spring-dashpot of the spheres (SmoothWall's law, friction optional; gpu/README.md); their reaction goes to
// that body. (SmoothWall engines in the scene keep computing their own contacts on the CPU.)
//
// Two modes:
//  - integrate = False (default): contacts only. O.engines = [ForceResetter(), GpuContactEngine(), <other
//    force engines>, NewtonIntegrator(damping=0)]. State goes to the device and forces come back every step.
//  - integrate = True ("resident"): the engine also moves the spheres (NewtonIntegrator's leapfrog with
//    damping 0), takes `substeps` steps of O.dt/substeps per YADE iteration on the device and writes the
//    state back at its end. It emulates on the device, at every sub-step, the segforce engines it finds in
//    O.engines before it (LayerRestoringForce, VelocityProfileStabilizer, SmoothWall, lids included), which
//    then only sample; it owns the SmoothWalls' z and vz from its first iteration on. O.engines =
//    [ForceResetter(), LayerRestoringForce(...), VelocityProfileStabilizer(...), SmoothWall(...),
//    GpuContactEngine(integrate=True, substeps=K), NewtonIntegrator(gravity=g, damping=0, dead=True)]: the
//    dead integrator holds gravity. Python sees the state only between iterations; rough walls (clumps)
//    must move with a prescribed velocity, planes of planeBodies too.
// Units SI throughout.
#pragma once

#include "EngineBase.hpp"

#include "segforce_gpu/ContactSystem.hpp"

#include <memory>

namespace segforce {

class GpuContactEngine : public EngineBase<GpuContactEngine> {
public:
	static constexpr const char* pyName = "GpuContactEngine";

	// ---- attributes (Python-visible, saved) ----
	std::string         device            = "auto"; // cuda | cpu | auto (CUDA when available): same results either way
	double              tc                = NaN;    // collision time [s] > 0; NaN: from the spheres' ViscElMat
	double              en                = NaN;    // normal restitution in (0, 1]; NaN: from the ViscElMat
	double              et                = NaN;    // tangential restitution in (0, 1]; NaN: from the ViscElMat
	double              frictionAngle     = NaN;    // [rad] >= 0, mu = tan(frictionAngle); NaN: from the ViscElMat
	double              skin              = NaN;    // Verlet distance [m] > 0; NaN: the smallest radius
	std::vector<int>    planeBodies;                // per plane: body whose z, v_z define it and that gets its reaction (-1: fixed)
	std::vector<int>    planeSides;                 // per plane: +1 spheres above it (bottom wall), -1 below (top wall)
	std::vector<double> planeZ;                     // per plane: height [m] of a fixed plane (planeBodies = -1)
	double              wallFrictionAngle = 0;      // [rad] in [0, pi/2): 0 frictionless planes
	double              wallMassRatio     = 1;      // m_eff/m of a sphere-plane contact, > 0 (1: rigid wall)
	bool                integrate         = false;  // resident mode (see above)
	int                 substeps          = 1;      // resident mode: steps of O.dt/substeps per iteration, >= 1

	void action() override;
	void pyRegisterClass(py::object scope) override;
	void validate(bool complete) const;

	py::dict    contactsDict();          // the contacts after the last step
	py::dict    timingsDict() const;     // seconds by phase, counters, memory
	void        resetTimings();
	std::string backendName() const;
	static py::tuple cudaInfo();         // (available, device or reason)

	template <class Archive> void serialize(Archive& ar, unsigned int);

private:
	// ---- derived state (rebuilt when needed, not saved) ----
	std::unique_ptr<gpu::ContactSystem> system_;
	std::vector<int>                    ids_;       // spheres taking part, by increasing id
	std::vector<int>                    dynamic_;   // per sphere: 1 dynamic stand-alone
	std::size_t                         bodySlots_ = 0;
	gpu::Settings                       settings_;
	double                              dtConfigured_ = 0;
	bool                                residentSet_  = false; // the mode and substeps of the last setUp
	int                                 substepsSet_  = 1;
	std::vector<gpu::PlaneWall>         planes_;
	std::vector<gpu::SavedContact>      pending_;   // histories loaded with the scene, for the first build
	bool                                loaded_ = false;
	std::vector<int>                    clumps_;    // resident mode: clumps of the members taking part
	std::vector<gpu::PlaneWall>         smoothWalls_;  // resident mode: the SmoothWall engines' planes, owned from the first iteration
	std::vector<int>                    smoothWallEngines_; // their indices in O.engines
	// resident mode: the emulated engines
	bool                                lrfReassigned_ = false, lrfSet_ = false;
	gpu::LayerRestoring                 lrf_;
	double                              hostSeconds_[4] = { 0, 0, 0, 0 }; // gather, scatter, write-back, setup

	void setUp();
	bool sphereSetChanged() const;
	void configure();
	void gather();
	void readPlanes();
	void scatterForces();
	void stepResident();
	void setFields();
	void setUpSmoothWalls();
	void writeBack();
};

} // namespace segforce

BOOST_CLASS_EXPORT_KEY2(segforce::GpuContactEngine, "segforce::GpuContactEngine")
