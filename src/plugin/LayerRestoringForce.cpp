#include "LayerRestoringForce.hpp"

#include "OffloadEngine.hpp"
#include "offload/LayerSums.hpp"

#include <algorithm>
#include <cmath>

namespace segforce {

void LayerRestoringForce::validate(bool complete) const
{
	if (!(k >= 0)) reject("k must be >= 0 N/m, got " + std::to_string(k));
	if (!std::isnan(layerThickness) && !(layerThickness > 0)) reject("layerThickness must be > 0 m, got " + std::to_string(layerThickness));
	if (!(samplePeriod > 0)) reject("samplePeriod must be > 0 s, got " + std::to_string(samplePeriod));
	if (!(avgEnd > avgStart)) reject("the averaging window must end after it starts (avgStart=" + std::to_string(avgStart) + " s, avgEnd=" + std::to_string(avgEnd) + " s)");
	if (!std::isnan(radiusThreshold) && !(radiusThreshold > 0)) reject("radiusThreshold must be > 0 m, got " + std::to_string(radiusThreshold));
	if (largeMask != 0 && !std::isnan(radiusThreshold)) reject("set either largeMask or radiusThreshold to tell the species apart, not both");
	if (mask == 0) reject("mask = 0 selects no body");
	if (!std::isnan(gravityZ) && !std::isfinite(gravityZ)) reject("gravityZ must be finite");
	if (complete && largeMask == 0 && std::isnan(radiusThreshold))
		reject("set largeMask (large spheres have groupMask & largeMask != 0) or radiusThreshold [m] to tell the species apart");
}

bool LayerRestoringForce::isLarge(const abi::SphereBody& b) const { return largeMask != 0 ? (b.mask & largeMask) != 0 : b.radius > radiusThreshold; }

void LayerRestoringForce::assign()
{
	std::vector<abi::SphereBody>& spheres = spheres_;
	abi::collectSpheres(scene, mask, spheres);
	if (spheres.empty()) reject("no dynamic stand-alone sphere matches mask " + std::to_string(mask));

	if (!assigned_) { // layer geometry is fixed at the first assignment and kept for the re-assignment
		if (std::isnan(layerThickness)) {
			double sumD = 0;
			int    n    = 0;
			for (const auto& b : spheres)
				if (isLarge(b)) sumD += 2 * b.radius, ++n;
			if (n == 0) reject("no large sphere to derive layerThickness (2.5 d_l) from; set layerThickness");
			h_ = 2.5 * sumD / n;
		} else
			h_ = layerThickness;
		if (std::isnan(zBottom)) {
			z0_ = Inf;
			for (const auto& b : spheres)
				z0_ = std::min(z0_, abi::pos(b)[2] - b.radius);
		} else
			z0_ = zBottom;
	}

	const std::size_t n = spheres.size();
	id_.resize(n), layer_.resize(n), large_.resize(n), mass_.resize(n);
	int nLayers = 0;
	for (std::size_t i = 0; i < n; ++i) {
		id_[i]    = spheres[i].id;
		large_[i] = isLarge(spheres[i]);
		mass_[i]  = spheres[i].mass;
		layer_[i] = std::max(0, int(std::floor((abi::pos(spheres[i])[2] - z0_) / h_)));
		nLayers   = std::max(nLayers, layer_[i] + 1);
	}
	nL_.assign(nLayers, 0), nS_.assign(nLayers, 0);
	mbarL_.assign(nLayers, 0), mbarS_.assign(nLayers, 0), cl_.assign(nLayers, 0);
	std::vector<double> volL(nLayers, 0), volS(nLayers, 0);
	for (std::size_t i = 0; i < n; ++i) {
		const int    l = layer_[i];
		const double v = 4. / 3. * M_PI * std::pow(spheres[i].radius, 3);
		if (large_[i]) ++nL_[l], mbarL_[l] += mass_[i], volL[l] += v;
		else
			++nS_[l], mbarS_[l] += mass_[i], volS[l] += v;
	}
	for (int l = 0; l < nLayers; ++l) {
		if (nL_[l]) mbarL_[l] /= nL_[l];
		if (nS_[l]) mbarS_[l] /= nS_[l];
		cl_[l] = volL[l] + volS[l] > 0 ? volL[l] / (volL[l] + volS[l]) : 0;
	}
	// A new membership starts a new average.
	samples_.assign(nLayers, 0);
	sampleTime_.clear(), seriesFl_.clear(), seriesFs_.clear();
	for (auto* v : { &sumFl_, &sumFl2_, &sumFs_, &sumFs2_, &sumResL_, &sumResS_, &sumZ_ })
		v->assign(nLayers, 0);
}

void LayerRestoringForce::computeForces()
{
	const int    nLayers = int(nL_.size());
	const int    n       = int(id_.size());
	const int    nt      = threads();
	const bool   par     = n > 4000 && nt > 1;
	const int    used    = par ? nt : 1;
	int          missing = -1;
#pragma omp parallel for schedule(static) num_threads(used) if (par) reduction(max : missing)
	for (int i = 0; i < n; ++i)
		if (abi::erased(scene, spheres_[i])) missing = std::max(missing, spheres_[i].id);
	if (missing >= 0)
		throw std::runtime_error(std::string(pyName) + ": body #" + std::to_string(missing) + " was erased while it belongs to a layer");
	// the sums of z per (layer, species) by the offload's chunk / group / total scheme over the members' index
	// (offload/LayerSums.hpp): the same bits for any thread count (a partial sum per thread gave runs on 1 and 2
	// threads other last bits of the measured F)
	offload::orderedSlotSums(
	    n, 2 * nLayers, [&](int i) { return abi::pos(spheres_[i])[2]; }, [&](int i) { return 2 * layer_[i] + large_[i]; }, used, par,
	    partial_, sums_);

	resL_.assign(nLayers, 0), resS_.assign(nLayers, 0), zMean_.assign(nLayers, NaN);
	for (int l = 0; l < nLayers; ++l) {
		const double sumS = sums_[2 * l], sumL = sums_[2 * l + 1];
		if (nL_[l] + nS_[l] > 0) zMean_[l] = (sumL + sumS) / (nL_[l] + nS_[l]);
		if (nL_[l] == 0 || nS_[l] == 0) continue; // one species only: nothing to restore
		const double dz = sumL / nL_[l] - sumS / nS_[l];
		resL_[l]        = -k * dz / nL_[l];
		resS_[l]        = k * dz / nS_[l];
	}
	// One thread: YADE's addForce writes bookkeeping shared by all threads, which slows threads adding at once.
	for (int i = 0; i < n; ++i) {
		const double f = large_[i] ? resL_[layer_[i]] : resS_[layer_[i]];
		if (f != 0) abi::addForce(scene, id_[i], Vector3r(0, 0, f));
	}
}

void LayerRestoringForce::sample()
{
	// at the step nearest each grid point (O.time accumulates O.dt and lands on a grid point only to rounding: a
	// driver stopping there must not lose the sample to it); in the offload's resident mode at the first iteration
	// that starts no earlier than half a step before it
	const double t = abi::time(scene), half = 0.5 * stepTime(); // a tie goes to the later step
	if (!(t > nextSample_ - half) || t > avgEnd + half) return;
	const double cosT = cosTheta();
	sampleTime_.push_back(t);
	for (std::size_t l = 0; l < nL_.size(); ++l) {
		if (nL_[l] == 0 || nS_[l] == 0) {
			seriesFl_.push_back(NaN), seriesFs_.push_back(NaN);
			continue;
		}
		const double fl = cosT - resL_[l] / (mbarL_[l] * g0);
		const double fs = cosT - resS_[l] / (mbarS_[l] * g0);
		seriesFl_.push_back(fl), seriesFs_.push_back(fs);
		++samples_[l];
		sumFl_[l] += fl, sumFl2_[l] += fl * fl;
		sumFs_[l] += fs, sumFs2_[l] += fs * fs;
		sumResL_[l] += resL_[l], sumResS_[l] += resS_[l];
		sumZ_[l] += zMean_[l];
	}
	// Next sample on the grid avgStart + j*samplePeriod, skipping grid points already passed.
	nextSample_ = avgStart + (std::floor((t - avgStart) / samplePeriod + 0.5) + 1) * samplePeriod;
}

void LayerRestoringForce::restoreSpheres()
{
	spheres_.resize(id_.size());
	for (std::size_t i = 0; i < id_.size(); ++i)
		if (!abi::sphereBody(scene, id_[i], spheres_[i]))
			throw std::runtime_error(std::string(pyName) + ": body #" + std::to_string(id_[i]) + " of a layer is no longer a dynamic sphere");
}

void LayerRestoringForce::action()
{
	abi::requireVerified(pyName);
	const double t          = abi::time(scene) + 0.5 * stepTime(); // at the step nearest the time (see sample())
	const double reassignAt = std::isnan(reassignTime) ? avgStart : reassignTime;
	if (!assigned_) {
		validate(true);
		gz_ = std::isnan(gravityZ) ? abi::newtonGravityZ(scene) : gravityZ;
		assign();
		assigned_   = true;
		reassigned_ = t > reassignAt; // the first assignment already is the late one
		nextSample_ = avgStart;
	} else if (!reassigned_ && t > reassignAt) {
		assign();
		reassigned_ = true;
	} else if (spheres_.size() != id_.size())
		restoreSpheres(); // after O.load
	computeForces();
	sample();
}

// The time step of the motion: O.dt, or a resident OffloadEngine's own step (an iteration is then many steps).
double LayerRestoringForce::stepTime() const
{
	for (const auto& e : scene->engines)
		if (auto* o = dynamic_cast<const OffloadEngine*>(e.get()); o && !o->dead && o->integrate && o->timeStep > 0) return o->timeStep;
	return abi::dt(scene);
}

int LayerRestoringForce::layerOfBody(int id) const
{
	for (std::size_t i = 0; i < id_.size(); ++i)
		if (id_[i] == id) return layer_[i];
	return -1;
}

py::dict LayerRestoringForce::profile() const
{
	py::list z, zMean, nl, ns, cl, resL, resS, fl, flStd, fs, fsStd, cnt, residual;
	const double cosT = cosTheta();
	auto mean = [](double sum, long n) { return n > 0 ? sum / n : NaN; };
	// the standard deviation in two passes over the kept series (their mean, then the squared deviations from it):
	// the one-pass (sum2 - sum^2/n)/(n - 1) cancels, to ~1e-7 of F for samples that all agree (a frozen bed). The
	// series hold every sample (sample() pushes one value per layer, assign() clears them with the sums, both are
	// saved); the one-pass form is only a guard against a mismatched size
	const std::size_t L = nL_.size(), K = sampleTime_.size();
	const bool        kept = seriesFl_.size() == K * L && seriesFs_.size() == K * L;
	auto stdev = [&](const std::vector<double>& series, double sum, double sum2, std::size_t l, long n) {
		if (n < 2) return NaN;
		if (!kept) return std::sqrt(std::max(0., (sum2 - sum * sum / n) / (n - 1)));
		const double m  = sum / n;
		double       ss = 0;
		for (std::size_t k = 0; k < K; ++k) {
			const double x = series[k * L + l];
			if (!std::isnan(x)) ss += (x - m) * (x - m);
		}
		return std::sqrt(ss / (n - 1));
	};
	for (std::size_t l = 0; l < nL_.size(); ++l) {
		const long   n  = samples_[l];
		const double Fl = mean(sumFl_[l], n), Fs = mean(sumFs_[l], n);
		z.append(z0_ + (l + 0.5) * h_);
		zMean.append(mean(sumZ_[l], n));
		nl.append(nL_[l]);
		ns.append(nS_[l]);
		cl.append(cl_[l]);
		resL.append(mean(sumResL_[l], n));
		resS.append(mean(sumResS_[l], n));
		fl.append(Fl);
		flStd.append(stdev(seriesFl_, sumFl_[l], sumFl2_[l], l, n));
		fs.append(Fs);
		fsStd.append(stdev(seriesFs_, sumFs_[l], sumFs2_[l], l, n));
		cnt.append(n);
		residual.append(cl_[l] * Fl + (1 - cl_[l]) * Fs - cosT);
	}
	py::dict d;
	d["z"] = z, d["zMean"] = zMean, d["N_l"] = nl, d["N_s"] = ns, d["c_l"] = cl;
	d["F_res_l"] = resL, d["F_res_s"] = resS;
	d["F_l"] = fl, d["F_l_std"] = flStd, d["F_s"] = fs, d["F_s_std"] = fsStd;
	d["n_l"] = cnt, d["n_s"] = cnt, d["sum_rule_residual"] = residual;
	d["cos_theta"] = assigned_ ? cosT : NaN;
	d["layer_thickness"] = assigned_ ? h_ : NaN;
	d["z_bottom"] = assigned_ ? z0_ : NaN;
	return d;
}

py::dict LayerRestoringForce::series() const
{
	const std::size_t L = nL_.size();
	py::list          t, fl, fs;
	for (std::size_t l = 0; l < L; ++l) {
		py::list a, b;
		for (std::size_t k = 0; k < sampleTime_.size(); ++k)
			a.append(seriesFl_[k * L + l]), b.append(seriesFs_[k * L + l]);
		fl.append(a), fs.append(b);
	}
	for (double x : sampleTime_)
		t.append(x);
	py::dict d;
	d["t"] = t, d["F_l"] = fl, d["F_s"] = fs;
	return d;
}

template <class Archive> void LayerRestoringForce::serialize(Archive& ar, unsigned int)
{
	serializeBase(ar);
	serializeAttributes(ar);
	ar& SEGFORCE_NVP(assigned_) & SEGFORCE_NVP(reassigned_);
	ar& SEGFORCE_NVP(h_) & SEGFORCE_NVP(z0_) & SEGFORCE_NVP(gz_) & SEGFORCE_NVP(nextSample_);
	ar& SEGFORCE_NVP(id_) & SEGFORCE_NVP(layer_) & SEGFORCE_NVP(large_) & SEGFORCE_NVP(mass_);
	ar& SEGFORCE_NVP(nL_) & SEGFORCE_NVP(nS_) & SEGFORCE_NVP(mbarL_) & SEGFORCE_NVP(mbarS_) & SEGFORCE_NVP(cl_);
	ar& SEGFORCE_NVP(samples_) & SEGFORCE_NVP(sumFl_) & SEGFORCE_NVP(sumFl2_) & SEGFORCE_NVP(sumFs_) & SEGFORCE_NVP(sumFs2_);
	ar& SEGFORCE_NVP(sumResL_) & SEGFORCE_NVP(sumResS_) & SEGFORCE_NVP(sumZ_);
	ar& SEGFORCE_NVP(sampleTime_);
	serializeReals(ar, "seriesFl_", seriesFl_);
	serializeReals(ar, "seriesFs_", seriesFs_);
}

void LayerRestoringForce::pyRegisterClass(py::object scope)
{
	if (!abi::admitPythonClass(pyName)) return;
	py::scope                           inScope(scope);
	PyEngineClass<LayerRestoringForce> c(
	        "Measures the segregation forces of a size-bidisperse mixture layer by layer with a restoring force "
	        "F_res,i = -k (zbar_i - zbar_j)/N_i on each sphere of species i, which also keeps the species mixed. "
	        "Spheres keep the layer of their first step until one re-assignment at reassignTime. Read the results "
	        "with profile(). SI units.");
	registerAttributes(c);
	c.cls().def("profile", &LayerRestoringForce::profile,
	                    "Per-layer results as a dict of lists: z (nominal layer centre), zMean (time-averaged mean z of the members), N_l, N_s, "
	                    "c_l (volume fraction of large spheres), F_res_l, F_res_s (mean restoring force per sphere [N]), F_l, F_l_std, F_s, "
	                    "F_s_std (segregation forces over m_i g0 and their standard deviations over the samples), n_l, n_s (sample counts; 0 "
	                    "where a species is missing, its values then NaN), sum_rule_residual (c_l F_l + c_s F_s - cos_theta); and the scalars "
	                    "cos_theta, layer_thickness [m], z_bottom [m].")
	        .def("series", &LayerRestoringForce::series,
	             "The samples behind profile(): a dict with t (sample times [s]) and F_l, F_s (per layer, the list of that layer's "
	             "Fhat at each sample; NaN where a species is missing).")
	        .def("layerOf", &LayerRestoringForce::layerOfBody, py::arg("id"), "Layer index of body id, -1 if it takes no part.");
	c.readonly<int>("nLayers", [](const LayerRestoringForce& e) { return int(e.nL_.size()); }, "Number of layers (0 before the first step).")
	        .readonly<bool>("reassigned", [](const LayerRestoringForce& e) { return e.reassigned_; }, "Whether the single re-assignment has happened.");
}

} // namespace segforce

BOOST_CLASS_EXPORT_IMPLEMENT(segforce::LayerRestoringForce)
