// LayerRestoringForce: measures the segregation forces F_l, F_s of a size-bidisperse mixture, layer by
// layer, with a spring-like restoring force that also keeps the species from segregating.
//
// At its first step the engine assigns each participating sphere (dynamic, stand-alone, groupMask & mask)
// to a horizontal layer of thickness layerThickness by its z; a sphere keeps its layer whatever its later
// z, until one re-assignment at reassignTime (the start of averaging by default). Every step, in every
// layer holding both species, each sphere of species i gets the vertical force
//     F_res,i = -k (zbar_i - zbar_j) / N_i,
// zbar_i being the mean z of the N_i spheres of species i in that layer, so the forces of a layer sum to
// zero. Averaged over [avgStart, avgEnd] (samples every samplePeriod), the force balance of species i,
// contacts + weight + restoring force = 0, gives its segregation force, normalized by its mean particle
// weight in Earth gravity g0 = 9.81 m/s^2 (also when g = 0):
//     Fhat_i = cos(theta) - F_res,i / (mbar_i g0),   cos(theta) = -g_z / g0.
// With c_i the volume fraction of species i in the layer, c_l Fhat_l + c_s Fhat_s = cos(theta) holds
// exactly for equal densities (the restoring forces cancel): profile() reports the residual.
// Samples and the re-assignment happen at the step nearest their time (O.time lands on them only to rounding; a
// time halfway between two steps goes to the later one);
// under OffloadEngine's resident mode, where an iteration is many steps, at the first iteration that starts no
// earlier than half a step before it (the flow driver's iterations end on these times).
#pragma once

#include "EngineBase.hpp"

namespace segforce {

#define SEGFORCE_LAYER_RESTORING_FORCE_ATTRIBUTES(A)                                                                                   \
	A(double, k, 100, "N/m", "Spring constant of the restoring force, >= 0.")                                                     \
	A(double, layerThickness, NaN, "m", "Layer thickness, > 0; NaN: 2.5 x the mean large diameter.")                               \
	A(double, zBottom, NaN, "m", "Lower edge of layer 0; NaN: the lowest sphere bottom at the first step.")                        \
	A(double, reassignTime, NaN, "s", "Time of the single re-assignment of spheres to layers; NaN: avgStart.")                     \
	A(double, avgStart, 0, "s", "Start of the averaging window.")                                                                   \
	A(double, avgEnd, Inf, "s", "End of the averaging window (> avgStart).")                                                        \
	A(double, samplePeriod, 0.01, "s", "Time between samples of the averages, > 0.")                                               \
	A(int, largeMask, 0, "", "Large spheres are those with groupMask & largeMask != 0 (0: use radiusThreshold).")                  \
	A(double, radiusThreshold, NaN, "m", "Large spheres are those with radius > radiusThreshold (NaN: use largeMask).")            \
	A(int, mask, -1, "", "Only dynamic stand-alone spheres with groupMask & mask != 0 take part.")                                 \
	A(double, gravityZ, NaN, "m/s^2", "z component of gravity; NaN: read NewtonIntegrator.gravity at the first step.")

class LayerRestoringForce : public EngineBase<LayerRestoringForce> {
public:
	static constexpr const char* pyName = "LayerRestoringForce";
	SEGFORCE_ATTRIBUTES(LayerRestoringForce, SEGFORCE_LAYER_RESTORING_FORCE_ATTRIBUTES)

	void action() override;
	void pyRegisterClass(py::object scope) override;
	// Consistency of the attributes; `complete`: also those needed to run (checked at the first step).
	void validate(bool complete) const;

	// Membership, for engines that emulate this one elsewhere (OffloadEngine's resident mode): per member
	// sphere its body id, layer and species (1: large).
	const std::vector<int>& memberIds() const { return id_; }
	const std::vector<int>& memberLayers() const { return layer_; }
	const std::vector<int>& memberLarge() const { return large_; }
	int                     layerCount() const { return int(nL_.size()); }
	bool                    reassigned() const { return reassigned_; }

	// Per-layer results as a dict of lists (see the Python docstring of profile()).
	py::dict profile() const;
	// The samples themselves: time [s] and, per layer, Fhat_l and Fhat_s of each sample (for error estimates that
	// account for the samples' correlation in time).
	py::dict series() const;
	int      layerOfBody(int id) const;

	template <class Archive> void serialize(Archive& ar, unsigned int);

private:
	// ---- state (saved, so that a loaded scene continues bit-identically) ----
	bool                assigned_ = false, reassigned_ = false;
	double              h_ = 0, z0_ = 0, gz_ = 0, nextSample_ = 0;
	std::vector<int>    id_, layer_, large_;   // per member sphere
	std::vector<double> mass_;                 // per member sphere [kg]
	std::vector<int>    nL_, nS_;              // per layer: member counts
	std::vector<double> mbarL_, mbarS_, cl_;   // per layer: mean masses [kg], volume fraction of large
	// per layer, accumulated over the samples: count, sums of Fhat and Fhat^2 per species, sums of
	// F_res per species [N], sum of the members' mean z [m]
	std::vector<long>   samples_;
	std::vector<double> sumFl_, sumFl2_, sumFs_, sumFs2_, sumResL_, sumResS_, sumZ_;
	// every sample: its time, and Fhat_l, Fhat_s per layer (layer-major per sample: nLayers values each; NaN where a
	// species is missing)
	std::vector<double> sampleTime_, seriesFl_, seriesFs_;

	// derived, not saved: the members' SphereBody (rebuilt from id_ after O.load); scratch of each step
	std::vector<abi::SphereBody> spheres_;
	std::vector<double>          resL_, resS_, zMean_;
	std::vector<double>          partial_, sums_; // scratch of computeForces (chunk partial sums, the per-slot totals)

	bool   isLarge(const abi::SphereBody& b) const;
	void   assign();
	void   restoreSpheres();
	void   computeForces();
	void   sample();
	double cosTheta() const { return -gz_ / g0 + 0.0; } // + 0.0: g = 0 gives +0, not -0
	double stepTime() const;
};

} // namespace segforce

BOOST_CLASS_EXPORT_KEY2(segforce::LayerRestoringForce, "segforce::LayerRestoringForce")
