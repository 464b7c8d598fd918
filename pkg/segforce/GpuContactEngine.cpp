#include "GpuContactEngine.hpp"

#include "LayerRestoringForce.hpp"
#include "SmoothWall.hpp"
#include "VelocityProfileStabilizer.hpp"

#include <boost/serialization/vector.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>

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

	// Python engines of the scene, in order (reading their attributes needs their Python objects).
	py::list pyEngines() { return py::list(omega().attr("engines")); }

	const char* const kCollidersAndLoops[] = { "InsertionSortCollider", "InteractionLoop", "SpatialQuickSortCollider", "PersistentTriangulationCollider",
		                                   "ZECollider", "FlatGridCollider", "GeneralIntegratorInsertionSortCollider" };

	struct MaterialLaw {
		double tc, en, et, frictionAngle;
	};

	// The contact law of the spheres, read through YADE's Python API (the ABI layer has no Material): all
	// must be ViscElMat with one (tc, en, et, frictionAngle), no moment resistance, no explicit stiffness.
	MaterialLaw readMaterialLaw(const std::vector<int>& ids, const char* cls)
	{
		Gil        gil;
		py::object bodies = omega().attr("bodies");
		bool       have   = false;
		MaterialLaw law {};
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

} // namespace

void GpuContactEngine::validate(bool complete) const
{
	if (device != "auto" && device != "cpu" && device != "cuda") reject("device must be 'cuda', 'cpu' or 'auto', got '" + device + "'");
	if (device == "cuda") {
		std::string info;
		if (!gpu::cudaAvailable(info)) reject("device='cuda' (--gpu) is not available here: " + info + ". Use device='cpu' (same results, slower)");
	}
	if (!std::isnan(tc) && !(tc > 0)) reject("tc must be > 0 s, got " + std::to_string(tc));
	if (!std::isnan(en) && !(en > 0 && en <= 1)) reject("en must lie in (0, 1], got " + std::to_string(en));
	if (!std::isnan(et) && !(et > 0 && et <= 1)) reject("et must lie in (0, 1], got " + std::to_string(et));
	if (!std::isnan(frictionAngle) && !(frictionAngle >= 0 && frictionAngle < M_PI / 2))
		reject("frictionAngle must lie in [0, pi/2) rad, got " + std::to_string(frictionAngle));
	if (!std::isnan(skin) && !(skin > 0 && std::isfinite(skin))) reject("skin must be > 0 m, got " + std::to_string(skin));
	if (planeSides.size() != planeBodies.size()) reject("planeSides needs one entry (+1 or -1) per entry of planeBodies");
	if (!planeZ.empty() && planeZ.size() != planeBodies.size()) reject("planeZ needs one entry per plane (or none)");
	if (planeBodies.size() > 8) reject("at most 8 planes");
	for (std::size_t k = 0; k < planeBodies.size(); ++k) {
		if (planeSides[k] != 1 && planeSides[k] != -1) reject("planeSides entries must be +1 (spheres above) or -1 (spheres below)");
		if (planeBodies[k] < -1) reject("planeBodies entries must be body ids or -1 (fixed plane at planeZ)");
		if (planeBodies[k] == -1 && (planeZ.empty() || !std::isfinite(planeZ[k]))) reject("a fixed plane (planeBodies = -1) needs its height in planeZ");
	}
	if (!(wallFrictionAngle >= 0 && wallFrictionAngle < M_PI / 2)) reject("wallFrictionAngle must lie in [0, pi/2) rad");
	if (!(wallMassRatio > 0 && std::isfinite(wallMassRatio))) reject("wallMassRatio must be > 0");
	if (substeps < 1) reject("substeps must be >= 1");
	if (substeps > 1 && !integrate) reject("substeps > 1 needs integrate=True (the engine then moves the spheres itself)");
	if (!complete) return;

	// ---- the scene around the engine (first step) ----
	Gil        gil;
	py::list   engines = pyEngines();
	bool       selfSeen = false, newtonSeen = false;
	for (py::ssize_t i = 0, n = py::len(engines); i < n; ++i) {
		py::object        e    = engines[i];
		const std::string name = pyClassName(e);
		const bool        dead = py::extract<bool>(e.attr("dead"));
		if (name == pyName) {
			if (selfSeen) reject("only one GpuContactEngine per scene");
			selfSeen = true;
		}
		for (const char* c : kCollidersAndLoops)
			if (name == c && !dead) reject(name + " is in O.engines: GpuContactEngine replaces the collider and InteractionLoop, remove them");
		if (name == "NewtonIntegrator") {
			newtonSeen = true;
			if (pyDouble(e, "damping") != 0 && integrate) reject("resident mode implements NewtonIntegrator(damping=0) only");
			if (integrate && !dead) reject("integrate=True moves the spheres itself: keep NewtonIntegrator (for gravity) but with dead=True");
			if (!integrate && dead) reject("NewtonIntegrator is dead: with integrate=False it must move the spheres");
		}
		if (integrate && selfSeen && !dead && (name == "LayerRestoringForce" || name == "VelocityProfileStabilizer" || name == "SmoothWall"))
			reject(name + " must come before GpuContactEngine in O.engines (resident mode emulates it from its state)");
	}
	if (!newtonSeen) reject(integrate ? "resident mode reads gravity from a NewtonIntegrator(dead=True) in O.engines" : "O.engines has no NewtonIntegrator");
	if (abi::isPeriodic(scene)) {
		py::object cell = omega().attr("cell");
		for (int r = 0; r < 3; ++r)
			for (int c = 0; c < 3; ++c)
				if ((r != c && py::extract<double>(cell.attr("hSize")[r][c]) != 0) || py::extract<double>(cell.attr("velGrad")[r][c]) != 0)
					reject("the periodic cell must be orthogonal and unsheared (hSize diagonal, velGrad zero)");
	}
}

void GpuContactEngine::setUp()
{
	const double t0 = now();
	gpu::ParticleSet p;
	const std::size_t slots = abi::bodySlots(scene);
	double            rMin  = Inf;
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
	const bool first = !system_;
	if (first) {
		std::string why;
		if (device != "cpu") system_ = gpu::makeCudaSystem(why);
		if (!system_ && device == "cuda") reject("device='cuda': " + why);
		if (!system_) system_ = gpu::makeCpuSystem(threads());
	}
	if (std::isnan(tc) || std::isnan(en) || std::isnan(et) || std::isnan(frictionAngle)) {
		const auto law = readMaterialLaw(p.id, pyName);
		if (std::isnan(tc)) tc = law.tc;
		if (std::isnan(en)) en = law.en;
		if (std::isnan(et)) et = law.et;
		if (std::isnan(frictionAngle)) frictionAngle = law.frictionAngle;
		validate(false);
	}
	if (std::isnan(skin)) skin = rMin; // best of 0.25, 0.5 and 1 r_min in benchmarks/gpu (R = 3, wall-driven shear)
	ids_ = p.id;
	dynamic_.assign(ids_.size(), 0);
	for (std::size_t q = 0; q < ids_.size(); ++q)
		dynamic_[q] = abi::isDynamic(scene, ids_[q]) && abi::clumpId(scene, ids_[q]) == -1;
	bodySlots_ = slots;
	residentSet_ = integrate, substepsSet_ = substeps;
	configure();
	system_->setParticles(p);
	if (loaded_) system_->loadHistory(pending_), loaded_ = false, pending_.clear();
	if (integrate) {
		gpu::Motion m;
		clumps_.clear();
		{
			Gil        gil;
			py::list   engines = pyEngines();
			for (py::ssize_t i = 0, n = py::len(engines); i < n; ++i)
				if (pyClassName(engines[i]) == "NewtonIntegrator") {
					py::object g = engines[i].attr("gravity");
					m.gravity    = { py::extract<double>(g[0]), py::extract<double>(g[1]), py::extract<double>(g[2]) };
				}
			py::object bodies = omega().attr("bodies");
			for (std::size_t q = 0; q < ids_.size(); ++q)
				if (dynamic_[q] && py::extract<int>(bodies[ids_[q]].attr("state").attr("blockedDOFs").attr("__len__")()) != 0)
					reject("resident mode: sphere #" + std::to_string(ids_[q]) + " has blocked degrees of freedom (only free or fully prescribed spheres)");
		}
		for (std::size_t q = 0; q < ids_.size(); ++q) {
			const Vector3r& I = abi::inertia(scene, ids_[q]);
			m.inertia.push_back({ I[0], I[1], I[2] });
			m.blockedDOFs.push_back(dynamic_[q] ? 0u : 63u);
			const int c = abi::clumpId(scene, ids_[q]);
			if (c >= 0 && std::find(clumps_.begin(), clumps_.end(), c) == clumps_.end()) {
				if (abi::isDynamic(scene, c)) reject("resident mode: clump #" + std::to_string(c) + " is dynamic; only clumps of prescribed velocity (rough walls)");
				if (abi::angVel(scene, c).squaredNorm() != 0) reject("resident mode: clump #" + std::to_string(c) + " rotates; only translating rough walls");
				clumps_.push_back(c);
			}
		}
		system_->setMotion(m);
		lrfSet_ = false;
		if (smoothWallEngines_.empty() && smoothWalls_.empty()) setUpSmoothWalls();
	}
	hostSeconds_[3] += now() - t0;
}

void GpuContactEngine::configure()
{
	const double dt  = abi::dt(scene) / substeps;
	settings_.law    = gpu::ViscElConstants::fromViscEl(tc, en, et, frictionAngle);
	settings_.dt     = dt;
	settings_.skin   = skin;
	settings_.periodic = abi::isPeriodic(scene);
	if (settings_.periodic)
		for (int a = 0; a < 3; ++a)
			settings_.cell[a] = abi::cellSize(scene)[a];
	system_->configure(settings_);
	dtConfigured_ = abi::dt(scene);
}

void GpuContactEngine::gather()
{
	const double t0 = now();
	const int    n  = int(ids_.size());
	double*      s  = system_->hostState();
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

void GpuContactEngine::readPlanes()
{
	planes_.clear();
	const double tan2 = std::pow(std::tan(wallFrictionAngle), 2);
	for (std::size_t k = 0; k < planeBodies.size(); ++k) {
		gpu::PlaneWall w;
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
			w.z = planeZ[k];
		planes_.push_back(w);
	}
	if (integrate) planes_.insert(planes_.end(), smoothWalls_.begin(), smoothWalls_.end());
	system_->setPlanes(planes_);
}

// Resident mode: the SmoothWall engines become planes of the device, lids included (SmoothWall's own lid
// motion, done with the iteration's long O.dt, is overwritten by ours after every iteration).
void GpuContactEngine::setUpSmoothWalls()
{
	Gil      gil;
	py::list engines = pyEngines();
	smoothWalls_.clear(), smoothWallEngines_.clear();
	for (py::ssize_t i = 0, n = py::len(engines); i < n; ++i) {
		py::object e = engines[i];
		if (pyClassName(e) != "SmoothWall" || py::extract<bool>(e.attr("dead"))) continue;
		gpu::PlaneWall w;
		w.side = py::extract<int>(e.attr("normal"));
		w.z = pyDouble(e, "z"), w.vz = pyDouble(e, "vz");
		w.tc = pyDouble(e, "tc"), w.lnEn = std::log(pyDouble(e, "en"));
		w.mask = py::extract<int>(e.attr("mask"));
		const double P = pyDouble(e, "pressure");
		if (P > 0) {
			const double A = abi::cellSize(scene)[0] * abi::cellSize(scene)[1];
			const double M = pyDouble(e, "mass");
			w.mass = std::isnan(M) ? P * A / g0 : M, w.applied = w.side * P * A, w.damping = pyDouble(e, "damping");
		} else
			w.vz = 0;
		smoothWalls_.push_back(w);
		smoothWallEngines_.push_back(int(i));
	}
}

void GpuContactEngine::scatterForces()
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
			const gpu::V3 r = system_->planeReaction(int(k));
			abi::addForce(scene, planeBodies[k], Vector3r(r.x, r.y, r.z));
		}
	hostSeconds_[1] += now() - t0;
}

// Resident mode: the segforce force engines before this one, emulated on the device.
void GpuContactEngine::setFields()
{
	Gil              gil;
	py::list         engines = pyEngines();
	py::object       lrf, vps;
	LayerRestoringForce*       lrfC = nullptr;
	VelocityProfileStabilizer* vpsC = nullptr;
	for (const auto& e : scene->engines) {
		if (e->dead) continue;
		if (auto* l = dynamic_cast<LayerRestoringForce*>(e.get())) {
			if (lrfC) reject("resident mode emulates one LayerRestoringForce only");
			lrfC = l;
		}
		if (auto* v = dynamic_cast<VelocityProfileStabilizer*>(e.get())) {
			if (vpsC) reject("resident mode emulates one VelocityProfileStabilizer only");
			vpsC = v;
		}
	}
	for (py::ssize_t i = 0, n = py::len(engines); i < n; ++i) {
		const std::string name = pyClassName(engines[i]);
		if (name == "LayerRestoringForce" && !py::extract<bool>(engines[i].attr("dead"))) lrf = engines[i];
		if (name == "VelocityProfileStabilizer" && !py::extract<bool>(engines[i].attr("dead"))) vps = engines[i];
	}
	const int     n = int(ids_.size());
	const double* s = system_->hostState();

	gpu::LayerRestoring lr;
	const bool          haveLrf = lrfC != nullptr;
	if (haveLrf) {
		const bool reassigned = py::extract<bool>(lrf.attr("reassigned"));
		if (!lrfSet_ || reassigned != lrfReassigned_) {
			py::dict prof = py::extract<py::dict>(lrf.attr("profile")());
			if (std::isnan(static_cast<double>(py::extract<double>(prof["layer_thickness"]))))
				reject("LayerRestoringForce has not assigned layers yet: it must come before GpuContactEngine in O.engines");
			const int L = int(py::len(prof["z"]));
			lr.k = lrfC->k, lr.nLayers = L;
			lr.layer.assign(n, -1), lr.large.assign(n, 0), lr.nLarge.assign(L, 0), lr.nSmall.assign(L, 0);
			std::vector<int> slot(abi::bodySlots(scene), -1); // body id -> index q of ids_
			for (int q = 0; q < n; ++q)
				slot[ids_[q]] = q;
			const auto &mid = lrfC->memberIds(), &mlayer = lrfC->memberLayers(), &mlarge = lrfC->memberLarge();
			for (std::size_t m = 0; m < mid.size(); ++m) {
				const int q = mid[m] < int(slot.size()) ? slot[mid[m]] : -1;
				if (q < 0 || !dynamic_[q]) reject("resident mode: LayerRestoringForce's member #" + std::to_string(mid[m]) + " is not a dynamic sphere of this engine");
				lr.layer[q] = mlayer[m];
				lr.large[q] = mlarge[m];
			}
			for (int q = 0; q < n; ++q)
				if (lr.layer[q] >= 0) {
					if (lr.layer[q] >= L) reject("resident mode: LayerRestoringForce reports layer " + std::to_string(lr.layer[q]) + " of " + std::to_string(L));
					++(lr.large[q] ? lr.nLarge : lr.nSmall)[lr.layer[q]];
				}
			for (int l = 0; l < L; ++l)
				if (lr.nLarge[l] != py::extract<int>(prof["N_l"][l]) || lr.nSmall[l] != py::extract<int>(prof["N_s"][l]))
					reject("resident mode could not reproduce LayerRestoringForce's species counts (layer " + std::to_string(l) + ")");
			lrfReassigned_ = reassigned;
			lrf_           = lr;
		}
		lrf_.k = lrfC->k;
	}

	gpu::StreamwiseStabilizer st;
	const bool               haveVps = vpsC != nullptr;
	if (haveVps) {
		// tabulated over the bed (and well beyond) from the engine's own velocityAt() and gainAt(), with nodes on
		// zBottom + j H/8192 so that the kinks of the analytic profiles at zeta = 0 and H fall on nodes (linear
		// interpolation is then exact for the linear profile and within ~1e-8 U for the others)
		double zLo = Inf, zHi = -Inf, rMax = 0;
		for (int q = 0; q < n; ++q)
			zLo = std::min(zLo, s[2 * n + q]), zHi = std::max(zHi, s[2 * n + q]);
		for (int id : ids_)
			rMax = std::max(rMax, abi::sphereRadius(scene, id));
		zLo -= 20 * rMax, zHi += 20 * rMax;
		const double H  = vpsC->H;
		double       dz = std::isfinite(H) && H > 0 ? H / 8192 : (zHi - zLo) / 8192;
		while ((zHi - zLo) / dz > 1 << 20)
			dz *= 2;
		const double base  = std::isfinite(H) && H > 0 ? vpsC->zBottom : zLo;
		const long   first = long(std::floor((zLo - base) / dz)), last = long(std::ceil((zHi - base) / dz));
		st.z0 = base + first * dz, st.dz = dz;
		const long nodes = last - first + 1;
		st.u.resize(nodes), st.kv.resize(nodes);
		for (long i = 0; i < nodes; ++i) {
			const double z = base + (first + i) * dz;
			st.u[i] = vpsC->velocityAt(z), st.kv[i] = vpsC->gainAt(z);
		}
		st.member.assign(n, 0);
		for (int q = 0; q < n; ++q)
			st.member[q] = dynamic_[q] && (abi::groupMask(scene, ids_[q]) & vpsC->mask) != 0;
	}
	system_->setFields(haveLrf ? &lrf_ : nullptr, haveVps ? &st : nullptr);
	lrfSet_ = true;
}

void GpuContactEngine::stepResident()
{
	setFields();
	system_->advance(substeps, planes_);
	for (std::size_t k = 0; k < smoothWalls_.size(); ++k)
		smoothWalls_[k] = planes_[planeBodies.size() + k];
	writeBack();
}

// Resident mode: the state after the sub-steps back into YADE's bodies (through the ABI layer's setters).
void GpuContactEngine::writeBack()
{
	const double  t0 = now();
	const int     n  = int(ids_.size());
	const double* s  = system_->hostState();
	for (int q = 0; q < n; ++q) {
		const Vector3r x(s[q], s[n + q], s[2 * n + q]);
		if (!dynamic_[q]) { // a wall sphere: prescribed velocity, only its position moves
			abi::setPos(scene, ids_[q], x);
			continue;
		}
		abi::setState(scene, ids_[q], x, Vector3r(s[3 * n + q], s[4 * n + q], s[5 * n + q]), Vector3r(s[6 * n + q], s[7 * n + q], s[8 * n + q]));
	}
	const double dt = settings_.dt;
	for (int c : clumps_) { // the walls' clumps follow their members (same sub-steps)
		Vector3r       x = abi::pos(scene, c);
		const Vector3r v = abi::vel(scene, c);
		for (int k = 0; k < substeps; ++k)
			x = x + v * dt;
		abi::setPos(scene, c, x);
	}
	for (std::size_t k = 0; k < planeBodies.size(); ++k) { // prescribed plane bodies move on
		const int b = planeBodies[k];
		if (b < 0) continue;
		Vector3r       x = abi::pos(scene, b);
		const Vector3r v = abi::vel(scene, b);
		for (int i = 0; i < substeps; ++i)
			x = x + v * dt;
		abi::setPos(scene, b, x);
	}
	if (!smoothWalls_.empty()) { // SmoothWall's lid state lives in its Python-visible attributes
		Gil      gil;
		py::list engines = pyEngines();
		for (std::size_t k = 0; k < smoothWalls_.size(); ++k) {
			py::object e = engines[smoothWallEngines_[k]];
			py::setattr(e, "z", py::object(smoothWalls_[k].z));
			py::setattr(e, "vz", py::object(smoothWalls_[k].vz));
		}
	}
	// a leaking run must stop (as SmoothWall does): no sphere centre behind a plane
	for (const auto& w : planes_)
		for (int q = 0; q < n; ++q)
			if (dynamic_[q] && (abi::groupMask(scene, ids_[q]) & w.mask) != 0 && !(w.side * (s[2 * n + q] - w.z) >= 0))
				throw std::runtime_error(std::string(pyName) + ": sphere #" + std::to_string(ids_[q]) + " is behind the plane at z = " + std::to_string(w.z)
				                         + " m: particles leak, the run is invalid");
	hostSeconds_[2] += now() - t0;
}

void GpuContactEngine::action()
{
	abi::requireVerified(pyName);
	const bool modeChanged = system_ && (integrate != residentSet_ || substeps != substepsSet_); // e.g. segforce.gpu.make_resident
	if (!system_ || modeChanged) validate(true);
	if (!system_ || modeChanged || abi::bodySlots(scene) != bodySlots_) setUp();
	if (abi::dt(scene) != dtConfigured_) configure();
	gather();
	readPlanes();
	if (integrate) stepResident();
	else {
		system_->computeForces();
		scatterForces();
	}
}

py::dict GpuContactEngine::contactsDict()
{
	std::vector<gpu::ContactRecord> c;
	if (system_) system_->contacts(c);
	py::list id1, id2, normal, force, normalForce, shearForce, branch, penetration;
	auto     v = [](const gpu::V3& a) { return Vector3r(a.x, a.y, a.z); };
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

py::dict GpuContactEngine::timingsDict() const
{
	py::dict d;
	if (system_) {
		const gpu::Timings& t = system_->timings();
		d["upload"] = t.upload, d["check"] = t.check, d["rebuild"] = t.rebuild, d["contacts"] = t.contacts;
		d["integrate"] = t.integrate, d["download"] = t.download, d["steps"] = t.steps, d["rebuilds"] = t.rebuilds;
		d["candidatePairs"] = system_->candidatePairs(), d["deviceBytes"] = system_->deviceBytes();
	}
	d["gather"] = hostSeconds_[0], d["scatter"] = hostSeconds_[1], d["writeBack"] = hostSeconds_[2], d["setUp"] = hostSeconds_[3];
	d["spheres"] = ids_.size();
	return d;
}

void GpuContactEngine::resetTimings()
{
	if (system_) system_->resetTimings();
	for (double& s : hostSeconds_)
		s = 0;
}

std::string GpuContactEngine::backendName() const { return system_ ? system_->name() : std::string("(not started)"); }

py::tuple GpuContactEngine::cudaInfo()
{
	std::string info;
	const bool  ok = gpu::cudaAvailable(info);
	return py::make_tuple(ok, info);
}

template <class Archive> void GpuContactEngine::serialize(Archive& ar, unsigned int)
{
	serializeBase(ar);
	ar& SEGFORCE_NVP(device);
	serializeReal(ar, "tc", tc);
	serializeReal(ar, "en", en);
	serializeReal(ar, "et", et);
	serializeReal(ar, "frictionAngle", frictionAngle);
	serializeReal(ar, "skin", skin);
	ar& SEGFORCE_NVP(planeBodies) & SEGFORCE_NVP(planeSides) & SEGFORCE_NVP(planeZ);
	serializeReal(ar, "wallFrictionAngle", wallFrictionAngle);
	serializeReal(ar, "wallMassRatio", wallMassRatio);
	ar& SEGFORCE_NVP(integrate) & SEGFORCE_NVP(substeps);
	// the histories of the contacts in progress, so that a loaded scene continues bit for bit
	std::vector<int>    contactIds;
	std::vector<double> contactHistory;
	if (Archive::is_saving::value && system_) {
		std::vector<gpu::SavedContact> c;
		system_->saveHistory(c);
		for (const auto& s : c) {
			contactIds.push_back(s.id1), contactIds.push_back(s.id2);
			for (int a = 0; a < 3; ++a)
				contactHistory.push_back(s.shear[a]);
			for (int a = 0; a < 3; ++a)
				contactHistory.push_back(s.normal[a]);
		}
	}
	std::vector<std::string> historyText; // exact round trip through XML archives
	if (Archive::is_saving::value)
		for (double x : contactHistory) {
			char buf[32];
			std::snprintf(buf, sizeof buf, "%.17g", x);
			historyText.push_back(buf);
		}
	ar& SEGFORCE_NVP(contactIds) & SEGFORCE_NVP(historyText);
	if (Archive::is_loading::value) {
		pending_.clear();
		for (std::size_t c = 0; 2 * c + 1 < contactIds.size() && 6 * c + 5 < historyText.size(); ++c) {
			gpu::SavedContact s;
			s.id1 = contactIds[2 * c], s.id2 = contactIds[2 * c + 1];
			for (int a = 0; a < 3; ++a)
				s.shear[a] = std::strtod(historyText[6 * c + a].c_str(), nullptr), s.normal[a] = std::strtod(historyText[6 * c + 3 + a].c_str(), nullptr);
			pending_.push_back(s);
		}
		loaded_ = true;
		system_.reset();
	}
}

void GpuContactEngine::pyRegisterClass(py::object scope)
{
	if (!abi::admitPythonClass(pyName)) return;
	py::scope                       inScope(scope);
	PyEngineClass<GpuContactEngine> c(
	        "Sphere contacts of the scene computed by segforce's contact offload on the GPU (CUDA) or the CPU, in place of "
	        "the collider and InteractionLoop: YADE's ViscElMat law (Ig2_Sphere_Sphere_ScGeom, Ip2_ViscElMat_ViscElMat_ViscElPhys, "
	        "Law2_ScGeom_ViscElPhys_Basic) reproduced to rounding, plus optional z-plane walls. integrate=True also moves the "
	        "spheres on the device for `substeps` steps per iteration (resident mode; see gpu/README.md). SI units.");
	c.attr("device", &GpuContactEngine::device, "'cuda' (refused with the reason where there is no CUDA build or GPU), 'cpu', or 'auto' (CUDA when available); same results either way.")
	        .attr("tc", &GpuContactEngine::tc, "Collision time [s]; NaN: from the spheres' ViscElMat.")
	        .attr("en", &GpuContactEngine::en, "Normal restitution in (0, 1]; NaN: from the spheres' ViscElMat.")
	        .attr("et", &GpuContactEngine::et, "Tangential restitution in (0, 1]; NaN: from the spheres' ViscElMat.")
	        .attr("frictionAngle", &GpuContactEngine::frictionAngle, "Friction angle [rad], mu = tan(frictionAngle); NaN: from the spheres' ViscElMat.")
	        .attr("skin", &GpuContactEngine::skin, "Verlet distance of the candidate pair list [m]; NaN: the smallest radius.")
	        .attr("planeZ", &GpuContactEngine::planeZ, "Per plane: height [m] of a fixed plane (planeBodies entry -1).")
	        .attr("wallFrictionAngle", &GpuContactEngine::wallFrictionAngle, "Friction angle of the planes [rad]; 0: frictionless.")
	        .attr("wallMassRatio", &GpuContactEngine::wallMassRatio, "Effective mass of a sphere-plane contact over the sphere's mass (1: rigid wall; YADE's ViscEl against a massless body: 0.5).")
	        .attr("integrate", &GpuContactEngine::integrate, "Resident mode: also move the spheres (NewtonIntegrator damping=0) on the device; see the class doc.")
	        .attr("substeps", &GpuContactEngine::substeps, "Resident mode: steps of O.dt/substeps per YADE iteration (>= 1).");
	c.attr("planeBodies", &GpuContactEngine::planeBodies,
	                              "Per plane: id of the body whose z and velocity define it and that receives its reaction; -1: fixed at planeZ.");
	c.attr("planeSides", &GpuContactEngine::planeSides, "Per plane: +1 spheres lie above it (bottom wall), -1 below (top wall).");
	c.cls().def("contacts", &GpuContactEngine::contactsDict,
	            "The contacts after the last step, as a dict of lists: id1 < id2, normal (unit, 1 to 2), force (on id2 [N]), normalForce, shearForce "
	            "(the elastic tangential force kept in the history [N]), branch ([m]), penetration ([m]).")
	        .def("timings", &GpuContactEngine::timingsDict,
	             "Seconds spent since the last resetTimings(), by phase: gather, upload, check, rebuild, contacts, integrate, download, scatter, "
	             "writeBack, setUp; counters steps, rebuilds; candidatePairs, deviceBytes, spheres.")
	        .def("resetTimings", &GpuContactEngine::resetTimings, "Zero the timings.")
	        .def("cudaInfo", &GpuContactEngine::cudaInfo, "(available, device description or reason) of the CUDA contact system.")
	        .staticmethod("cudaInfo")
	        .add_property("backend", &GpuContactEngine::backendName, "The contact system in use ('cuda (<device>)' or 'cpu (<threads>)').");
}

} // namespace segforce

BOOST_CLASS_EXPORT_IMPLEMENT(segforce::GpuContactEngine)
