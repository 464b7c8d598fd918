// ContactSystem: the contact offload's interface, with two implementations of one algorithm:
//   "cpu"  (CpuContactSystem.cpp): the reference, used in tests and as the fallback;
//   "cuda" (CudaContactSystem.cu): the same steps as CUDA kernels, built into segforce_offload_cuda.so, which is
//          opened only on request (dlopen), so that nothing else ever needs the CUDA runtime.
// Both give the same bits for the same input (identical per-element code from ContactLaw.hpp and
// Algorithm.hpp, identical orders of summation), which the tests check.
//
// The algorithm, per step:
//  1. Verlet check: rebuild the candidate pair list when some pair that is not in it may have come into
//     contact since the last build (bound from the build-time cell grid, see Algorithm.hpp).
//  2. Rebuild when needed: cell grid over the periodic cell (or the bounding box), candidate pairs (i < j,
//     admissible, closer than r_i + r_j + skin), sorted by (i, j); each pair in contact before keeps its
//     history (tangential force, normal), so contacts survive any number of rebuilds.
//  3. Every candidate pair takes one step of the contact law (pairStep): contacts start, go on or end.
//  4. Each sphere sums its pairs' forces and torques in a fixed order, then its plane-wall contacts.
// Besides contacts only (forces handed to the caller), the system can integrate the motion itself for
// several steps (advance(), "resident" mode: the state stays on the device between calls).
#pragma once

#include "ContactLaw.hpp"

#include <cstddef>
#include <memory>
#include <string>
#include <vector>

namespace segforce { namespace offload {

constexpr int kMaxPlanes = 8; // plane walls a system takes (the CPU path sums them per chunk on the stack)

// The spheres, in increasing id order. Static data: set again whenever it changes.
struct ParticleSet {
	std::vector<int>    id;        // caller's body ids, strictly increasing
	std::vector<double> radius;    // [m] > 0
	std::vector<double> mass;      // [kg] >= 0
	std::vector<int>    groupMask; // two spheres interact only if their masks share a bit
	std::vector<int>    clump;     // -1: stand-alone; members of one clump never interact with each other
	std::vector<int>    touchesPlanes; // 1: plane walls act on it (dynamic stand-alone spheres); empty: all
	std::size_t         size() const { return id.size(); }
};

struct Settings {
	ViscElConstants law;                   // sphere-sphere and sphere-wall constants
	double          dt       = 0;          // time step [s] > 0
	double          skin     = 0;          // Verlet distance [m] > 0
	bool            periodic = false;      // periodic in x, y and z (YADE's cell), else open space
	double          cell[3]  = { 0, 0, 0 }; // edges of the orthogonal periodic cell [m]
};

// Motion integration for advance(): YADE's NewtonIntegrator (leapfrog, its non-viscous damping), for stand-alone
// spheres. blockedDOFs bits as YADE's State: x y z = 1 2 4, rotations 8 16 32; 63: velocity prescribed.
struct Motion {
	V3                    gravity = { 0, 0, 0 }; // [m/s^2]
	double                damping = 0;           // NewtonIntegrator.damping, in [0, 1)
	std::vector<V3>       inertia;               // per sphere [kg m^2]
	std::vector<unsigned> blockedDOFs;           // per sphere
	std::vector<V3>       force;                 // per sphere: a constant force besides contacts [N] (ForceEngine); empty: none
};

// A rigid wall for advance(): a clump of wall spheres moving as one body, translation only (rough walls, rough lid).
// Its members (blockedDOFs 63) take its velocity at every step; on its free axes it moves as NewtonIntegrator moves
// a clump, under the sum of its members' forces, the applied force and gravity.
struct RigidWall {
	std::vector<int> members;          // sphere indices, increasing
	double           mass     = 0;     // [kg], > 0 when freeAxes != 0
	unsigned         freeAxes = 0;     // bit a set: axis a is integrated; the others keep their velocity
	V3               vel      = { 0, 0, 0 }; // [m/s]
	V3               applied  = { 0, 0, 0 }; // constant force on the body [N] (ForceEngine)
	V3               displacement = { 0, 0, 0 }; // out: how far it moved during the last advance() [m]
};

// A force field besides contacts, evaluated on the device every step of advance() (see Fields.hpp).
struct LayerRestoring { // segforce::LayerRestoringForce
	double           k = 0;           // [N/m]
	int              nLayers = 0;
	std::vector<int> layer, large;    // per sphere: layer index (-1: none), 1 if large
	std::vector<int> nLarge, nSmall;  // per layer
};
struct StreamwiseStabilizer { // segforce::VelocityProfileStabilizer as a table in z
	double              z0 = 0, dz = 0; // base height and node spacing [m]: node i sits at z0 + (first + i) dz
	int                 first = 0;      // index of node 0 from the base: a table extended or moved keeps its nodes, to the bit
	std::vector<double> u, kv;          // imposed velocity [m/s] and gain [kg/s] at the nodes
	std::vector<int>    member;         // per sphere: 1 if it takes part
};

// One contact after the last step (diagnostics, tests, stress).
struct ContactRecord {
	int    id1, id2;       // body ids, id1 < id2
	V3     normal;         // unit, from id1 to id2
	V3     force;          // total on id2 [N] (id1 gets -force)
	V3     normalForce;    // its normal part [N]
	V3     shearForce;     // the elastic tangential force kept in the history [N]
	V3     branch;         // (pos2 + shift) - pos1 [m]
	double penetration;    // [m]
};

// A contact's history in a form that outlives the system (O.save): keyed by body ids.
struct SavedContact {
	int    id1, id2;
	double shear[3], normal[3];
};

// Seconds accumulated over the steps, by phase, and counters.
struct Timings {
	double upload = 0, check = 0, rebuild = 0, contacts = 0, integrate = 0, download = 0;
	long   steps = 0, rebuilds = 0;
};

class ContactSystem {
public:
	virtual ~ContactSystem() = default;
	virtual std::string name() const = 0; // "cpu" or "cuda (<device>)"

	// Throw std::invalid_argument on inconsistent input.
	virtual void configure(const Settings& s) = 0;
	// Contacts between spheres present before and after keep their history (matched by id).
	virtual void setParticles(const ParticleSet& p) = 0;
	virtual void setPlanes(const std::vector<PlaneWall>& planes) = 0; // may change every step

	// Host staging, structure of arrays over the n spheres: state = x, y, z, vx, vy, vz, wx, wy, wz (9n),
	// forces = fx, fy, fz, tx, ty, tz (6n). Pinned memory for CUDA.
	virtual double*       hostState()        = 0;
	virtual const double* hostForces() const = 0;

	// One step of contacts from hostState() into hostForces() (and the plane reactions).
	virtual void computeForces() = 0;
	// Force of the spheres on plane k during the last step [N].
	virtual V3 planeReaction(int k) const = 0;

	// Resident mode: upload hostState(), take `steps` steps of contacts, fields and integration on the
	// device, download the state into hostState(). Planes move as PlaneWall says (movePlane), rigid walls as
	// RigidWall says (`walls` in: their velocities and applied forces, or empty to keep those held); their state
	// after the steps is returned in `planes` and `walls`, and each plane's normal force on the spheres at every
	// step (along its side, >= 0) in planeForces[k * steps + s].
	virtual void setMotion(const Motion& m)                                             = 0;
	virtual void setFields(const LayerRestoring* lrf, const StreamwiseStabilizer* vps) = 0;
	virtual void setRigidWalls(const std::vector<RigidWall>& walls)                     = 0;
	virtual void advance(int steps, std::vector<PlaneWall>& planes, std::vector<RigidWall>& walls, std::vector<double>& planeForces) = 0;
	void         advance(int steps, std::vector<PlaneWall>& planes) // without rigid walls' or planes' outputs
	{
		std::vector<RigidWall> walls;
		std::vector<double>    forces;
		advance(steps, planes, walls, forces);
	}

	virtual void contacts(std::vector<ContactRecord>& out)           = 0;
	virtual void saveHistory(std::vector<SavedContact>& out)         = 0;
	virtual void loadHistory(const std::vector<SavedContact>& in)    = 0; // after setParticles
	virtual std::size_t candidatePairs() const                       = 0;
	virtual std::size_t deviceBytes() const                          = 0; // memory held on the device
	virtual const Timings& timings() const                           = 0;
	virtual void           resetTimings()                            = 0;
};

// The CPU reference; threads <= 0: OpenMP's default.
std::unique_ptr<ContactSystem> makeCpuSystem(int threads = 0);

// The CUDA system, or nullptr with the reason in `why` (no CUDA build, no driver, no device).
std::unique_ptr<ContactSystem> makeCudaSystem(std::string& why);
// Whether makeCudaSystem would succeed; `info` names the device or says why not. Cheap after the first call.
bool cudaAvailable(std::string& info);
// Benchmark helpers (false without CUDA): copy bandwidths [bytes/s] (device-to-device counting bytes read and
// written; pinned host to device; device to host), and the device's free and total memory [bytes].
bool cudaBandwidth(double& d2d, double& h2d, double& d2h);
bool cudaMemory(double& freeBytes, double& totalBytes);

}} // namespace segforce::offload
