#include "OffloadEngine.hpp"

#include "LayerRestoringForce.hpp"
#include "SmoothWall.hpp"
#include "VelocityProfileStabilizer.hpp"

#include <boost/serialization/vector.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>

namespace segforce {

namespace {

	double now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

	// Holds the GIL for a scope (the engine runs in YADE's simulation thread).
	struct Gil {
		PyGILState_STATE s = PyGILState_Ensure();
		~Gil() { PyGILState_Release(s); }
	};

	py::object omega() { return py::import("yade.wrapper").attr("Omega")(); }

	std::string pyClassName(const py::object& o) { return py::extract<std::string>(o.attr("__class__").attr("__name__")); }

	double pyDouble(const py::object& o, const char* attr) { return py::extract<double>(o.attr(attr)); }

	const char* const kCollidersAndLoops[] = { "InsertionSortCollider", "InteractionLoop", "SpatialQuickSortCollider", "PersistentTriangulationCollider",
		                                   "ZECollider", "FlatGridCollider", "GeneralIntegratorInsertionSortCollider" };
	// What resident mode carries besides the offload itself: before it, LayerRestoringForce (it assigns its layers at
	// its first step and samples between iterations); after it, the engines that then do nothing of their own.
	const char* const kCarriedAfter[] = { "SmoothWall", "VelocityProfileStabilizer", "ForceEngine" };

	struct MaterialLaw {
		double tc, en, et, frictionAngle;
	};

	// The contact law of the spheres, read through YADE's Python API (the ABI layer has no Material): all
	// must be ViscElMat with one (tc, en, et, frictionAngle), no moment resistance, no explicit stiffness.
	MaterialLaw readMaterialLaw(const std::vector<int>& ids, const char* cls)
	{
		Gil              gil;
		py::object       bodies = omega().attr("bodies");
		bool             have   = false;
		MaterialLaw      law {};
		std::vector<int> seen;
		for (int id : ids) {
			py::object m   = bodies[id].attr("material");
			const int  mid = py::extract<int>(m.attr("id"));
			if (mid >= 0 && std::find(seen.begin(), seen.end(), mid) != seen.end()) continue;
			if (mid >= 0) seen.push_back(mid);
			const std::string name = pyClassName(m);
			if (name != "ViscElMat")
				throw BadAttribute(cls, "sphere #" + std::to_string(id) + " has a " + name + "; the contact offload implements ViscElMat contacts only");
			const MaterialLaw l { pyDouble(m, "tc"), pyDouble(m, "en"), pyDouble(m, "et"), pyDouble(m, "frictionAngle") };
			if (!std::isfinite(l.tc) || !std::isfinite(l.en) || !std::isfinite(l.et))
				throw BadAttribute(cls, "ViscElMat of sphere #" + std::to_string(id) + " must set tc, en and et (the offload takes stiffness from them)");
			if (pyDouble(m, "mR") != 0) throw BadAttribute(cls, "ViscElMat with moment resistance (mR != 0) is not implemented");
			for (const char* k : { "kn", "ks", "cn", "cs" })
				if (std::isfinite(pyDouble(m, k))) throw BadAttribute(cls, std::string("ViscElMat with explicit ") + k + " is not implemented (give tc, en, et)");
			if (!have) law = l, have = true;
			else if (l.tc != law.tc || l.en != law.en || l.et != law.et || l.frictionAngle != law.frictionAngle)
				throw BadAttribute(cls, "all spheres must share one ViscElMat law (tc, en, et, frictionAngle); sphere #" + std::to_string(id) + " differs");
		}
		if (!have) throw BadAttribute(cls, "no sphere to read the ViscElMat law from");
		return law;
	}

	py::object bytesOf(const void* data, std::size_t n)
	{
		return py::object(py::handle<>(PyBytes_FromStringAndSize(static_cast<const char*>(data), Py_ssize_t(n))));
	}

	offload::V3 v3(const Vector3r& v) { return { v[0], v[1], v[2] }; }

} // namespace

void OffloadEngine::validate(bool complete) const
{
	if (device != "auto" && device != "cpu" && device != "cuda") reject("device must be 'cuda', 'cpu' or 'auto', got '" + device + "'");
	if (device == "cuda") {
		std::string info;
		if (!offload::cudaAvailable(info)) reject("device='cuda' (--gpu) is not available here: " + info + ". Use device='cpu' (same results, slower)");
	}
	if (!std::isnan(tc) && !(tc > 0)) reject("tc must be > 0 s, got " + std::to_string(tc));
	if (!std::isnan(en) && !(en > 0 && en <= 1)) reject("en must lie in (0, 1], got " + std::to_string(en));
	if (!std::isnan(et) && !(et > 0 && et <= 1)) reject("et must lie in (0, 1], got " + std::to_string(et));
	if (!std::isnan(frictionAngle) && !(frictionAngle >= 0 && frictionAngle < M_PI / 2))
		reject("frictionAngle must lie in [0, pi/2) rad, got " + std::to_string(frictionAngle));
	if (!std::isnan(skin) && !(skin > 0 && std::isfinite(skin))) reject("skin must be > 0 m, got " + std::to_string(skin));
	if (planeSides.size() != planeBodies.size()) reject("planeSides needs one entry (+1 or -1) per entry of planeBodies");
	if (!planeZ.empty() && planeZ.size() != planeBodies.size()) reject("planeZ needs one entry per plane (or none)");
	if (planeBodies.size() > std::size_t(offload::kMaxPlanes)) reject("at most " + std::to_string(offload::kMaxPlanes) + " planes");
	for (std::size_t k = 0; k < planeBodies.size(); ++k) {
		if (planeSides[k] != 1 && planeSides[k] != -1) reject("planeSides entries must be +1 (spheres above) or -1 (spheres below)");
		if (planeBodies[k] < -1) reject("planeBodies entries must be body ids or -1 (fixed plane at planeZ)");
		if (planeBodies[k] == -1 && (planeZ.empty() || !std::isfinite(planeZ[k]))) reject("a fixed plane (planeBodies = -1) needs its height in planeZ");
	}
	if (!(wallFrictionAngle >= 0 && wallFrictionAngle < M_PI / 2)) reject("wallFrictionAngle must lie in [0, pi/2) rad");
	if (!(wallMassRatio > 0 && std::isfinite(wallMassRatio))) reject("wallMassRatio must be > 0");
	if (substeps < 1) reject("substeps must be >= 1");
	if (substeps > 1 && !integrate) reject("substeps > 1 needs integrate=True (the engine then takes the whole step itself)");
	if (!std::isnan(timeStep) && !(timeStep > 0 && std::isfinite(timeStep))) reject("timeStep must be > 0 s, got " + std::to_string(timeStep));
	if (!complete) return;

	// ---- the scene around the engine (first step) ----
	Gil  gil;
	bool selfSeen = false, newtonSeen = false;
	for (const auto& e : scene->engines) {
		const std::string name = e->getClassName();
		if (name == pyName) {
			if (selfSeen) reject("only one OffloadEngine per scene");
			selfSeen = true;
		}
		for (const char* c : kCollidersAndLoops)
			if (name == c && !e->dead) reject(name + " is in O.engines: OffloadEngine replaces the collider and InteractionLoop, remove them");
		if (name == "NewtonIntegrator") {
			newtonSeen = true;
			if (integrate && !e->dead) reject("integrate=True takes the whole step: keep NewtonIntegrator (for gravity and damping) but with dead=True");
			if (!integrate && e->dead) reject("NewtonIntegrator is dead: with integrate=False it must move the spheres");
		}
	}
	if (!newtonSeen) reject(integrate ? "resident mode reads gravity and damping from a NewtonIntegrator(dead=True) in O.engines" : "O.engines has no NewtonIntegrator");
	if (integrate) checkResidentEngines();
	if (abi::isPeriodic(scene)) {
		py::object cell = omega().attr("cell");
		for (int r = 0; r < 3; ++r)
			for (int c = 0; c < 3; ++c)
				if ((r != c && py::extract<double>(cell.attr("hSize")[r][c]) != 0) || py::extract<double>(cell.attr("velGrad")[r][c]) != 0)
					reject("the periodic cell must be orthogonal and unsheared (hSize diagonal, velGrad zero)");
	}
}

// Resident mode takes the whole step: every live engine must be one it carries, in an order where it can.
void OffloadEngine::checkResidentEngines() const
{
	bool selfSeen = false;
	for (const auto& e : scene->engines) {
		if (e->dead) continue;
		const std::string name = e->getClassName();
		if (name == pyName) {
			selfSeen = true;
			continue;
		}
		if (name == "ForceResetter" || name == "NewtonIntegrator") continue;
		if (name == "LayerRestoringForce") {
			if (selfSeen) reject("resident mode: LayerRestoringForce must come before OffloadEngine in O.engines (it assigns its layers at its first step)");
			continue;
		}
		const bool carried = std::find_if(std::begin(kCarriedAfter), std::end(kCarriedAfter), [&](const char* c) { return name == c; }) != std::end(kCarriedAfter);
		if (!carried)
			reject("resident mode takes the whole step and does not carry " + name
			       + " (it carries LayerRestoringForce, SmoothWall, VelocityProfileStabilizer, ForceEngine and NewtonIntegrator's gravity and damping): "
			         "remove it, or use integrate=False (contacts only), which leaves YADE's engines running");
		if (!selfSeen) reject("resident mode: " + name + " must come after OffloadEngine in O.engines (segforce.offload.make_resident orders them)");
	}
}

void OffloadEngine::setUp()
{
	const double        t0 = now();
	offload::ParticleSet p;
	const std::size_t   slots = abi::bodySlots(scene);
	double              rMin  = Inf;
	for (std::size_t id = 0; id < slots; ++id) {
		if (!abi::body(scene, id)) continue;
		const double r = abi::sphereRadius(scene, int(id));
		if (std::isnan(r)) continue; // not a sphere (clumps, walls)
		p.id.push_back(int(id));
		p.radius.push_back(r);
		p.mass.push_back(abi::mass(scene, int(id)));
		p.groupMask.push_back(abi::groupMask(scene, int(id)));
		p.clump.push_back(abi::clumpId(scene, int(id)));
		rMin = std::min(rMin, r);
	}
	if (p.id.empty()) reject("the scene has no sphere");
	p.touchesPlanes.resize(p.id.size());
	for (std::size_t q = 0; q < p.id.size(); ++q)
		p.touchesPlanes[q] = abi::isDynamic(scene, p.id[q]) && p.clump[q] == -1;
	if (!system_) {
		std::string why;
		if (device != "cpu") system_ = offload::makeCudaSystem(why);
		if (!system_ && device == "cuda") reject("device='cuda': " + why);
		if (!system_) system_ = offload::makeCpuSystem(threads());
	}
	if (std::isnan(tc) || std::isnan(en) || std::isnan(et) || std::isnan(frictionAngle)) {
		const auto law = readMaterialLaw(p.id, pyName);
		if (std::isnan(tc)) tc = law.tc;
		if (std::isnan(en)) en = law.en;
		if (std::isnan(et)) et = law.et;
		if (std::isnan(frictionAngle)) frictionAngle = law.frictionAngle;
		validate(false);
	}
	if (std::isnan(skin)) skin = rMin; // best of 0.25, 0.5 and 1 r_min in benchmarks/offload (R = 3, wall-driven shear)
	if (integrate && std::isnan(timeStep)) timeStep = abi::dt(scene) / substeps;
	ids_ = p.id;
	dynamic_.assign(ids_.size(), 0);
	for (std::size_t q = 0; q < ids_.size(); ++q)
		dynamic_[q] = abi::isDynamic(scene, ids_[q]) && abi::clumpId(scene, ids_[q]) == -1;
	bodySlots_   = slots;
	residentSet_ = integrate;
	configure();
	system_->setParticles(p);
	if (loaded_) system_->loadHistory(pending_), loaded_ = false, pending_.clear();
	if (integrate) {
		motion_ = offload::Motion {};
		rigidWalls_.clear(), rigidClumps_.clear();
		std::map<int, int> wallOf; // clump id -> rigid wall
		for (std::size_t q = 0; q < ids_.size(); ++q) {
			const int id = ids_[q];
			const Vector3r& I = abi::inertia(scene, id);
			motion_.inertia.push_back({ I[0], I[1], I[2] });
			motion_.blockedDOFs.push_back(dynamic_[q] ? 0u : 63u);
			if (dynamic_[q] && abi::blockedDOFs(scene, id) != 0)
				reject("resident mode: sphere #" + std::to_string(id) + " has blocked degrees of freedom (only free spheres, or wall spheres of prescribed velocity)");
			const int c = abi::clumpId(scene, id);
			if (c < 0) continue;
			auto w = wallOf.find(c);
			if (w == wallOf.end()) {
				const unsigned blocked = abi::blockedDOFs(scene, c);
				if ((blocked & 56u) != 56u && abi::angVel(scene, c).squaredNorm() != 0)
					reject("resident mode: clump #" + std::to_string(c) + " may rotate; rough walls translate only (block its rotations, XYZ)");
				offload::RigidWall rw;
				rw.freeAxes = ~blocked & 7u;
				rw.mass     = abi::mass(scene, c);
				if (rw.freeAxes && !(rw.mass > 0)) reject("resident mode: clump #" + std::to_string(c) + " is free to move but has no mass");
				w = wallOf.emplace(c, int(rigidWalls_.size())).first;
				rigidWalls_.push_back(rw), rigidClumps_.push_back(c);
			}
			rigidWalls_[w->second].members.push_back(int(q));
		}
		system_->setRigidWalls(rigidWalls_);
		lrfSet_ = false, lrfMembers_ = -1;
	}
	hostSeconds_[3] += now() - t0;
}

void OffloadEngine::configure()
{
	const double dt    = integrate ? timeStep : abi::dt(scene);
	settings_.law      = offload::ViscElConstants::fromViscEl(tc, en, et, frictionAngle);
	settings_.dt       = dt;
	settings_.skin     = skin;
	settings_.periodic = abi::isPeriodic(scene);
	if (settings_.periodic)
		for (int a = 0; a < 3; ++a)
			settings_.cell[a] = abi::cellSize(scene)[a];
	system_->configure(settings_);
	dtConfigured_ = dt;
}

void OffloadEngine::gather()
{
	const double t0     = now();
	const int    n      = int(ids_.size());
	double*      s      = system_->hostState();
	int          erased = 0;
#pragma omp parallel for schedule(static) num_threads(threads()) reduction(+ : erased)
	for (int q = 0; q < n; ++q) {
		if (!abi::body(scene, ids_[q])) {
			++erased;
			continue;
		}
		const Vector3r &x = abi::pos(scene, ids_[q]), &v = abi::vel(scene, ids_[q]), &w = abi::angVel(scene, ids_[q]);
		for (int a = 0; a < 3; ++a)
			s[a * n + q] = x[a], s[(3 + a) * n + q] = v[a], s[(6 + a) * n + q] = w[a];
	}
	if (erased) { // bodies erased since the last step: take the new set (histories of the others are kept)
		setUp();
		return gather();
	}
	hostSeconds_[0] += now() - t0;
}

// The planes of this step: those of planeBodies/planeZ, then (resident mode) the SmoothWall engines'.
void OffloadEngine::readPlanes()
{
	planes_.clear();
	const double tan2 = std::pow(std::tan(wallFrictionAngle), 2);
	for (std::size_t k = 0; k < planeBodies.size(); ++k) {
		offload::PlaneWall w;
		w.side = planeSides[k], w.tan2Friction = tan2, w.massRatio = wallMassRatio;
		w.tc = tc, w.lnEn = std::log(en); // the spheres' own law (SmoothWall's default)
		const int b = planeBodies[k];
		if (b >= 0) {
			if (std::size_t(b) >= abi::bodySlots(scene) || !abi::body(scene, b)) reject("plane body #" + std::to_string(b) + " does not exist");
			if (integrate && abi::isDynamic(scene, b))
				reject("resident mode: plane body #" + std::to_string(b) + " is dynamic; use a SmoothWall with pressure for a free lid");
			const Vector3r &x = abi::pos(scene, b), &v = abi::vel(scene, b);
			w.z = x[2], w.vx = v[0], w.vy = v[1], w.vz = v[2];
		} else
			w.z = planeZ[k], w.fixed = 1;
		planes_.push_back(w);
	}
	smoothWalls_.clear();
	if (integrate)
		for (const auto& engine : scene->engines)
			if (auto* e = dynamic_cast<SmoothWall*>(engine.get()); e && !e->dead) {
				e->scene = scene; // YADE sets it when an engine runs; this one runs after us (and a loaded scene starts stale)
				smoothWalls_.push_back(e);
			}
	for (SmoothWall* e : smoothWalls_) { // read at every iteration: a change of pressure, height or law from Python counts
		e->validate(true);
		offload::PlaneWall w;
		w.side = e->normal, w.z = e->z, w.vz = e->vz;
		w.tc = e->tc, w.lnEn = std::log(e->en), w.mask = e->mask;
		if (e->pressure > 0) w.mass = e->lidMass(), w.applied = e->normal * e->pressure * abi::cellSize(scene)[0] * abi::cellSize(scene)[1], w.damping = e->extraDamping();
		else
			w.fixed = 1;
		planes_.push_back(w);
	}
	system_->setPlanes(planes_);
}

void OffloadEngine::scatterForces()
{
	const double  t0 = now();
	const int     n  = int(ids_.size());
	const double* f  = system_->hostForces();
	// One thread: ForceContainer::addForce writes a per-thread maximum id that sits in one cache line for all
	// threads, so parallel calls contend (measured on 16 cores: 1.7 ms for 20k spheres, against ~0.3 ms alone).
	for (int q = 0; q < n; ++q) {
		const Vector3r force(f[q], f[n + q], f[2 * n + q]), torque(f[3 * n + q], f[4 * n + q], f[5 * n + q]);
		if (force != Vector3r::Zero()) abi::addForce(scene, ids_[q], force);
		if (torque != Vector3r::Zero()) abi::addTorque(scene, ids_[q], torque);
	}
	for (std::size_t k = 0; k < planeBodies.size(); ++k)
		if (planeBodies[k] >= 0) {
			const offload::V3 r = system_->planeReaction(int(k));
			abi::addForce(scene, planeBodies[k], Vector3r(r.x, r.y, r.z));
		}
	hostSeconds_[1] += now() - t0;
}

// Resident mode, every iteration: NewtonIntegrator's gravity and damping, the ForceEngines' forces, the rigid walls'
// velocities, as the scene holds them now.
void OffloadEngine::readCarried()
{
	Gil             gil;
	offload::Motion m;
	m.inertia = motion_.inertia, m.blockedDOFs = motion_.blockedDOFs;
	std::map<int, int> sphereIndex, wallIndex;
	for (std::size_t q = 0; q < ids_.size(); ++q)
		sphereIndex[ids_[q]] = int(q);
	bool freed = false; // a wall fixed or freed from Python (a gap stage fixing its lid): the axes it moves on
	for (std::size_t w = 0; w < rigidClumps_.size(); ++w) {
		const int c = rigidClumps_[w];
		wallIndex[c] = int(w);
		rigidWalls_[w].vel = v3(abi::vel(scene, c)), rigidWalls_[w].applied = offload::zero3();
		const unsigned axes = ~abi::blockedDOFs(scene, c) & 7u;
		if (axes != rigidWalls_[w].freeAxes) {
			if ((abi::blockedDOFs(scene, c) & 56u) != 56u) reject("resident mode: clump #" + std::to_string(c) + " may rotate; rough walls translate only");
			rigidWalls_[w].freeAxes = axes, freed = true;
		}
	}
	if (freed) system_->setRigidWalls(rigidWalls_);
	for (const auto& e : scene->engines) {
		const std::string name = e->getClassName();
		if (e->dead && name != "NewtonIntegrator") continue; // the integrator is dead in resident mode: it holds gravity and damping
		py::object o(e);
		if (name == "NewtonIntegrator") {
			py::object g = o.attr("gravity");
			m.gravity    = { py::extract<double>(g[0]), py::extract<double>(g[1]), py::extract<double>(g[2]) };
			m.damping    = pyDouble(o, "damping");
		} else if (name == "ForceEngine") {
			py::object   f = o.attr("force");
			const offload::V3 F = { py::extract<double>(f[0]), py::extract<double>(f[1]), py::extract<double>(f[2]) };
			py::list     ids(o.attr("ids"));
			for (py::ssize_t i = 0, n = py::len(ids); i < n; ++i) {
				const int id = py::extract<int>(ids[i]);
				auto      s  = sphereIndex.find(id);
				auto      w  = wallIndex.find(id);
				if (s != sphereIndex.end() && dynamic_[s->second]) {
					if (m.force.empty()) m.force.assign(ids_.size(), offload::zero3());
					m.force[s->second] = m.force[s->second] + F;
				} else if (w != wallIndex.end())
					rigidWalls_[w->second].applied = rigidWalls_[w->second].applied + F;
				else
					reject("resident mode: ForceEngine '" + e->label + "' acts on body #" + std::to_string(id)
					       + ", which is neither a free sphere nor a rough wall's clump: it cannot be carried");
			}
		}
	}
	const bool same = m.gravity.x == motion_.gravity.x && m.gravity.y == motion_.gravity.y && m.gravity.z == motion_.gravity.z && m.damping == motion_.damping
	        && m.force.size() == motion_.force.size()
	        && std::equal(m.force.begin(), m.force.end(), motion_.force.begin(), [](const offload::V3& a, const offload::V3& b) {
		           return a.x == b.x && a.y == b.y && a.z == b.z;
	           });
	if (!same || !lrfSet_) {
		motion_ = std::move(m);
		system_->setMotion(motion_);
	}
}

// Resident mode: LayerRestoringForce and VelocityProfileStabilizer as fields of the offload.
void OffloadEngine::setFields()
{
	LayerRestoringForce*       lrf = nullptr;
	VelocityProfileStabilizer* vps = nullptr;
	for (const auto& e : scene->engines) {
		if (e->dead) continue;
		if (auto* l = dynamic_cast<LayerRestoringForce*>(e.get())) {
			if (lrf) reject("resident mode carries one LayerRestoringForce only");
			lrf = l;
		}
		if (auto* v = dynamic_cast<VelocityProfileStabilizer*>(e.get())) {
			if (vps) reject("resident mode carries one VelocityProfileStabilizer only");
			vps        = v;
			vps->scene = scene; // it runs after us
		}
	}
	const int     n = int(ids_.size());
	const double* s = system_->hostState();

	if (lrf) {
		if (lrf->layerCount() == 0) reject("LayerRestoringForce has not assigned layers yet: it must come before OffloadEngine in O.engines");
		const int members = int(lrf->memberIds().size());
		if (!lrfSet_ || lrf->reassigned() != lrfReassigned_ || members != lrfMembers_) {
			const int L = lrf->layerCount();
			lrf_.nLayers = L;
			lrf_.layer.assign(n, -1), lrf_.large.assign(n, 0), lrf_.nLarge.assign(L, 0), lrf_.nSmall.assign(L, 0);
			std::vector<int> slot(abi::bodySlots(scene), -1); // body id -> index q of ids_
			for (int q = 0; q < n; ++q)
				slot[ids_[q]] = q;
			const auto &mid = lrf->memberIds(), &mlayer = lrf->memberLayers(), &mlarge = lrf->memberLarge();
			for (std::size_t k = 0; k < mid.size(); ++k) {
				const int q = mid[k] < int(slot.size()) ? slot[mid[k]] : -1;
				if (q < 0 || !dynamic_[q]) reject("resident mode: LayerRestoringForce's member #" + std::to_string(mid[k]) + " is not a free sphere of this engine");
				if (mlayer[k] < 0 || mlayer[k] >= L) reject("resident mode: LayerRestoringForce reports layer " + std::to_string(mlayer[k]) + " of " + std::to_string(L));
				lrf_.layer[q] = mlayer[k], lrf_.large[q] = mlarge[k];
				++(mlarge[k] ? lrf_.nLarge : lrf_.nSmall)[mlayer[k]];
			}
			lrfReassigned_ = lrf->reassigned(), lrfMembers_ = members;
		}
		lrf_.k = lrf->k;
	}

	offload::StreamwiseStabilizer st;
	if (vps) {
		vps->validate(true);
		// tabulated over the bed (and well beyond) from the engine's own velocityAt() and gainAt(), with nodes on
		// zBottom + j H/8192 so that the kinks of the analytic profiles at zeta = 0 and H fall on nodes (linear
		// interpolation is then exact for the linear profile and within ~1e-8 U for the others)
		double zLo = Inf, zHi = -Inf, rMax = 0;
		for (int q = 0; q < n; ++q)
			zLo = std::min(zLo, s[2 * n + q]), zHi = std::max(zHi, s[2 * n + q]);
		for (int id : ids_)
			rMax = std::max(rMax, abi::sphereRadius(scene, id));
		zLo -= 20 * rMax, zHi += 20 * rMax;
		const double H  = vps->H;
		double       dz = std::isfinite(H) && H > 0 ? H / 8192 : (zHi - zLo) / 8192;
		while ((zHi - zLo) / dz > 1 << 20)
			dz *= 2;
		const double base  = std::isfinite(H) && H > 0 ? vps->zBottom : zLo;
		const long   first = long(std::floor((zLo - base) / dz)), last = long(std::ceil((zHi - base) / dz));
		st.z0 = base, st.first = int(first), st.dz = dz;
		const long nodes = last - first + 1;
		st.u.resize(nodes), st.kv.resize(nodes);
		for (long i = 0; i < nodes; ++i) {
			const double z = base + (first + i) * dz;
			st.u[i] = vps->velocityAt(z), st.kv[i] = vps->gainAt(z);
		}
		st.member.assign(n, 0);
		for (int q = 0; q < n; ++q)
			st.member[q] = dynamic_[q] && (abi::groupMask(scene, ids_[q]) & vps->mask) != 0;
	}
	system_->setFields(lrf ? &lrf_ : nullptr, vps ? &st : nullptr);
	lrfSet_ = true;
}

void OffloadEngine::stepResident()
{
	checkResidentEngines(); // every iteration: an engine added since the first one is refused too
	const double dtBlock = abi::dt(scene);
	if (!(std::abs(dtBlock - substeps * timeStep) <= 1e-12 * dtBlock))
		reject("resident mode: O.dt = " + std::to_string(dtBlock) + " s must equal substeps x timeStep = " + std::to_string(substeps) + " x "
		       + std::to_string(timeStep) + " s (segforce.offload.make_resident sets both)");
	readCarried();
	readPlanes();
	setFields();
	std::vector<double> planeForces;
	system_->advance(substeps, planes_, rigidWalls_, planeForces);
	writeBack(planeForces);
}

// Resident mode: the state after the sub-steps back into YADE's bodies and the carried engines.
void OffloadEngine::writeBack(const std::vector<double>& planeForces)
{
	const double  t0 = now();
	const int     n  = int(ids_.size());
	const double* s  = system_->hostState();
	for (int q = 0; q < n; ++q) { // a block that broke stops the run here, with a message
		for (int k = 0; k < 9; ++k)
			if (!std::isfinite(s[k * n + q]))
				throw std::runtime_error(std::string(pyName) + ": sphere #" + std::to_string(ids_[q]) + " has a non-finite position or velocity after the "
				                         + std::to_string(substeps) + " steps ending at t = " + std::to_string(abi::time(scene) + abi::dt(scene))
				                         + " s: the run is unstable (time step, stiffness or a force out of bounds)");
	}
	for (int q = 0; q < n; ++q) {
		const Vector3r x(s[q], s[n + q], s[2 * n + q]);
		if (!dynamic_[q]) { // a wall sphere: its velocity is its wall's
			abi::setState(scene, ids_[q], x, Vector3r(s[3 * n + q], s[4 * n + q], s[5 * n + q]), abi::angVel(scene, ids_[q]));
			continue;
		}
		abi::setState(scene, ids_[q], x, Vector3r(s[3 * n + q], s[4 * n + q], s[5 * n + q]), Vector3r(s[6 * n + q], s[7 * n + q], s[8 * n + q]));
	}
	for (std::size_t w = 0; w < rigidWalls_.size(); ++w) { // the walls' clumps follow their members
		const int              c = rigidClumps_[w];
		const offload::V3&     d = rigidWalls_[w].displacement;
		const offload::V3&     v = rigidWalls_[w].vel;
		abi::setState(scene, c, abi::pos(scene, c) + Vector3r(d.x, d.y, d.z), Vector3r(v.x, v.y, v.z), abi::angVel(scene, c));
	}
	const double dt = settings_.dt;
	for (std::size_t k = 0; k < planeBodies.size(); ++k) { // prescribed plane bodies move on
		const int b = planeBodies[k];
		if (b < 0) continue;
		Vector3r       x = abi::pos(scene, b);
		const Vector3r v = abi::vel(scene, b);
		for (int i = 0; i < substeps; ++i)
			x = x + v * dt;
		abi::setPos(scene, b, x);
	}
	for (std::size_t k = 0; k < smoothWalls_.size(); ++k) { // SmoothWall's state lives in its attributes
		SmoothWall*               e = smoothWalls_[k];
		const offload::PlaneWall& p = planes_[planeBodies.size() + k];
		e->z = p.z, e->vz = p.vz;
		e->addToAverage(planeForces.data() + (planeBodies.size() + k) * substeps, substeps);
	}
	// a leaking run must stop (as SmoothWall does): no sphere centre behind a plane
	for (const auto& w : planes_)
		for (int q = 0; q < n; ++q)
			if (dynamic_[q] && (abi::groupMask(scene, ids_[q]) & w.mask) != 0 && !(w.side * (s[2 * n + q] - w.z) >= 0))
				throw std::runtime_error(std::string(pyName) + ": sphere #" + std::to_string(ids_[q]) + " is behind the plane at z = " + std::to_string(w.z)
				                         + " m: particles leak, the run is invalid");
	for (const auto& e : scene->engines) { // the engines after this one do nothing of their own in this iteration
		if (dynamic_cast<SmoothWall*>(e.get()) || dynamic_cast<VelocityProfileStabilizer*>(e.get())) e->scene = scene;
		if (auto* w = dynamic_cast<SmoothWall*>(e.get())) w->markEmulated();
		else if (auto* v = dynamic_cast<VelocityProfileStabilizer*>(e.get()))
			v->markEmulated();
	}
	hostSeconds_[2] += now() - t0;
}

void OffloadEngine::action()
{
	abi::requireVerified(pyName);
	const bool modeChanged = system_ && integrate != residentSet_; // e.g. segforce.offload.make_resident
	if (!system_ || modeChanged) validate(true);
	if (!system_ || modeChanged || abi::bodySlots(scene) != bodySlots_) setUp();
	if ((integrate ? timeStep : abi::dt(scene)) != dtConfigured_) configure();
	gather();
	if (integrate) stepResident();
	else {
		readPlanes();
		system_->computeForces();
		scatterForces();
	}
}

py::dict OffloadEngine::contactsDict()
{
	std::vector<offload::ContactRecord> c;
	if (system_) system_->contacts(c);
	py::list id1, id2, normal, force, normalForce, shearForce, branch, penetration;
	auto     v = [](const offload::V3& a) { return Vector3r(a.x, a.y, a.z); };
	for (const auto& r : c) {
		id1.append(r.id1), id2.append(r.id2), penetration.append(r.penetration);
		normal.append(v(r.normal)), force.append(v(r.force)), normalForce.append(v(r.normalForce));
		shearForce.append(v(r.shearForce)), branch.append(v(r.branch));
	}
	py::dict d;
	d["id1"] = id1, d["id2"] = id2, d["normal"] = normal, d["force"] = force, d["normalForce"] = normalForce;
	d["shearForce"] = shearForce, d["branch"] = branch, d["penetration"] = penetration;
	return d;
}

// The spheres' state as the offload holds it, in bulk (the sampler reads it with numpy.frombuffer): ids (int32),
// pos and vel (float64, x of every sphere, then y, then z), radius (float64).
py::dict OffloadEngine::sphereStateDict() const
{
	py::dict d;
	if (!system_) return d;
	const int     n = int(ids_.size());
	const double* s = const_cast<offload::ContactSystem&>(*system_).hostState();
	std::vector<int32_t> ids(ids_.begin(), ids_.end());
	std::vector<double>  r(n);
	for (int q = 0; q < n; ++q)
		r[q] = abi::sphereRadius(scene, ids_[q]);
	d["ids"] = bytesOf(ids.data(), ids.size() * sizeof(int32_t));
	d["pos"] = bytesOf(s, 3 * std::size_t(n) * sizeof(double));
	d["vel"] = bytesOf(s + 3 * std::size_t(n), 3 * std::size_t(n) * sizeof(double));
	d["radius"] = bytesOf(r.data(), r.size() * sizeof(double));
	return d;
}

// The contact (Love-Weber) stress per horizontal slab, as YADE's getStressProfile_contact defines it from
// O.interactions (empty under the offload): for each contact, the normal plus elastic shear force f on body 2 and
// the branch b = x1 - x2 (periodic image), pairs of two fixed bodies left out; f b^T / volume goes to the slab
// [zRef + k dz, zRef + (k+1) dz) holding both centres, or is shared among the slabs the branch crosses in proportion
// to its length in each. Returns nCell x 3 x 3 float64 (row-major) as bytes.
py::object OffloadEngine::contactStress(double volume, int nCell, double dz, double zRef)
{
	if (!(volume > 0) || nCell < 0 || !(dz > 0)) reject("contactStress needs volume > 0, nCell >= 0, dz > 0");
	std::vector<double> stress(9 * std::size_t(std::max(nCell, 0)), 0.);
	std::vector<offload::ContactRecord> c;
	if (system_) system_->contacts(c);
	const double L[3] = { abi::isPeriodic(scene) ? abi::cellSize(scene)[0] : 0., abi::isPeriodic(scene) ? abi::cellSize(scene)[1] : 0.,
		              abi::isPeriodic(scene) ? abi::cellSize(scene)[2] : 0. };
	auto add = [&](int k, const offload::V3& f, const double* b, double w) {
		if (k < 0 || k >= nCell) return;
		const double fa[3] = { f.x, f.y, f.z };
		for (int i = 0; i < 3; ++i)
			for (int j = 0; j < 3; ++j)
				stress[9 * std::size_t(k) + 3 * i + j] += fa[i] * (b[j] * w) / volume;
	};
	for (const auto& r : c) {
		if (!abi::isDynamic(scene, r.id1) && !abi::isDynamic(scene, r.id2)) continue;
		const Vector3r &p1 = abi::pos(scene, r.id1), &p2 = abi::pos(scene, r.id2);
		double          b[3];
		for (int a = 0; a < 3; ++a)
			b[a] = (p1[a] - p2[a]) - (L[a] > 0 ? L[a] * std::rint((p1[a] - p2[a]) / L[a]) : 0.);
		const offload::V3 f  = r.normalForce + r.shearForce;
		const int         n1 = int(std::floor((p1[2] - zRef) / dz)), n2 = int(std::floor((p2[2] - zRef) / dz));
		if (n1 == n2) {
			add(n1, f, b, 1.);
			continue;
		}
		const int    lo = std::min(n1, n2), hi = std::max(n1, n2);
		const double zlo = (n1 < n2 ? p1[2] : p2[2]) - zRef, zhi = (n1 < n2 ? p2[2] : p1[2]) - zRef;
		const double norm = std::sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]);
		const double stretch = std::sqrt(1.0 + 1.0 / (b[2] * b[2]) * (b[0] * b[0] + b[1] * b[1]));
		for (int k = lo; k <= hi; ++k) { // the branch's length in slab k, along it
			const double part = k == lo ? dz - (zlo - lo * dz) : (k == hi ? zhi - hi * dz : dz);
			const double u[3] = { b[0] / norm, b[1] / norm, b[2] / norm };
			add(k, f, u, part * stretch);
		}
	}
	return bytesOf(stress.data(), stress.size() * sizeof(double));
}

py::object OffloadEngine::penetrations()
{
	std::vector<offload::ContactRecord> c;
	if (system_) system_->contacts(c);
	std::vector<double> pd(c.size());
	for (std::size_t k = 0; k < c.size(); ++k)
		pd[k] = c[k].penetration;
	return bytesOf(pd.data(), pd.size() * sizeof(double));
}

py::dict OffloadEngine::timingsDict() const
{
	py::dict d;
	if (system_) {
		const offload::Timings& t = system_->timings();
		d["upload"] = t.upload, d["check"] = t.check, d["rebuild"] = t.rebuild, d["contacts"] = t.contacts;
		d["integrate"] = t.integrate, d["download"] = t.download, d["steps"] = t.steps, d["rebuilds"] = t.rebuilds;
		d["candidatePairs"] = system_->candidatePairs(), d["deviceBytes"] = system_->deviceBytes();
	}
	d["gather"] = hostSeconds_[0], d["scatter"] = hostSeconds_[1], d["writeBack"] = hostSeconds_[2], d["setUp"] = hostSeconds_[3];
	d["spheres"] = ids_.size();
	return d;
}

void OffloadEngine::resetTimings()
{
	if (system_) system_->resetTimings();
	for (double& s : hostSeconds_)
		s = 0;
}

std::string OffloadEngine::backendName() const { return system_ ? system_->name() : std::string("(not started)"); }

py::tuple OffloadEngine::cudaInfo()
{
	std::string info;
	const bool  ok = offload::cudaAvailable(info);
	return py::make_tuple(ok, info);
}

template <class Archive> void OffloadEngine::serialize(Archive& ar, unsigned int)
{
	serializeBase(ar);
	serializeAttributes(ar);
	// the histories of the contacts in progress, so that a loaded scene continues bit for bit
	std::vector<int>    contactIds;
	std::vector<double> contactHistory;
	if (Archive::is_saving::value && system_) {
		std::vector<offload::SavedContact> c;
		system_->saveHistory(c);
		for (const auto& s : c) {
			contactIds.push_back(s.id1), contactIds.push_back(s.id2);
			for (int a = 0; a < 3; ++a)
				contactHistory.push_back(s.shear[a]);
			for (int a = 0; a < 3; ++a)
				contactHistory.push_back(s.normal[a]);
		}
	}
	ar& SEGFORCE_NVP(contactIds);
	serializeReals(ar, "contactHistory", contactHistory); // exact round trip through XML archives
	if (Archive::is_loading::value) {
		pending_.clear();
		for (std::size_t c = 0; 2 * c + 1 < contactIds.size() && 6 * c + 5 < contactHistory.size(); ++c) {
			offload::SavedContact s;
			s.id1 = contactIds[2 * c], s.id2 = contactIds[2 * c + 1];
			for (int a = 0; a < 3; ++a)
				s.shear[a] = contactHistory[6 * c + a], s.normal[a] = contactHistory[6 * c + 3 + a];
			pending_.push_back(s);
		}
		loaded_ = true;
		system_.reset();
	}
}

void OffloadEngine::pyRegisterClass(py::object scope)
{
	if (!abi::admitPythonClass(pyName)) return;
	py::scope                    inScope(scope);
	PyEngineClass<OffloadEngine> c(
	        "Sphere contacts of the scene computed by segforce's contact offload on the GPU (CUDA) or the CPU cores, in place of "
	        "the collider and InteractionLoop: YADE's ViscElMat law (Ig2_Sphere_Sphere_ScGeom, Ip2_ViscElMat_ViscElMat_ViscElPhys, "
	        "Law2_ScGeom_ViscElPhys_Basic) reproduced to rounding, plus optional z-plane walls. integrate=True (resident mode) takes the "
	        "whole step for `substeps` steps per iteration, with the engines it carries (LayerRestoringForce, SmoothWall, "
	        "VelocityProfileStabilizer, ForceEngine, rough walls, NewtonIntegrator's gravity and damping) and refuses others; see "
	        "src/offload/README.md. SI units.");
	registerAttributes(c);
	c.cls().def("contacts", &OffloadEngine::contactsDict,
	            "The contacts after the last step, as a dict of lists: id1 < id2, normal (unit, 1 to 2), force (on id2 [N]), normalForce, shearForce "
	            "(the elastic tangential force kept in the history [N]), branch ([m]), penetration ([m]).")
	        .def("sphereState", &OffloadEngine::sphereStateDict,
	             "The spheres' state as the offload holds it, in bulk: a dict of bytes, ids (int32), pos and vel (float64: every sphere's x, then "
	             "y, then z), radius (float64); read with numpy.frombuffer.")
	        .def("contactStress", &OffloadEngine::contactStress, (py::arg("volume"), py::arg("nCell"), py::arg("dz"), py::arg("zRef")),
	             "The contact (Love-Weber) stress of the offload's contacts per slab [zRef + k dz, zRef + (k+1) dz) of the given volume, as "
	             "YADE's getStressProfile_contact defines it (bytes: nCell x 3 x 3 float64).")
	        .def("penetrations", &OffloadEngine::penetrations, "The overlap of every contact after the last step [m], in bulk (bytes of float64).")
	        .def("timings", &OffloadEngine::timingsDict,
	             "Seconds spent since the last resetTimings(), by phase: gather, upload, check, rebuild, contacts, integrate, download, scatter, "
	             "writeBack, setUp; counters steps, rebuilds; candidatePairs, deviceBytes, spheres.")
	        .def("resetTimings", &OffloadEngine::resetTimings, "Zero the timings.")
	        .def("cudaInfo", &OffloadEngine::cudaInfo, "(available, device description or reason) of the CUDA contact system.")
	        .staticmethod("cudaInfo")
	        .add_property("backend", &OffloadEngine::backendName, "The contact system in use ('cuda (<device>)' or 'cpu (<threads>)').");
}

} // namespace segforce

BOOST_CLASS_EXPORT_IMPLEMENT(segforce::OffloadEngine)
