// VelocityProfileStabilizer: imposes a streamwise velocity profile u(z) on a sheared bed with a small force
//     F_x = k_v(z) [u(z) - u_x]
// on every participating sphere (dynamic, stand-alone, groupMask & mask) at every step. Only the x
// component of force is touched. Heights are measured from zBottom: zeta = z - zBottom.
// Profiles (H: gap height, U: velocity scale):
//     linear       u = U zeta/H
//     exponential  u = U exp(expK (zeta/H - 1)), expK given, or from u(0)/U = expU0 (expK = -ln expU0)
//     parabolic    u = 4 U (zeta/H - zeta^2/H^2)
//     table        u linearly interpolated in (zTable, uTable), held constant beyond its ends
// zeta is clamped to [0, H] for the analytic profiles. The gain k_v varies linearly from kvBottom at
// zeta = 0 to kvTop at zeta = H (constant when they are equal; over the table's span when H is not set).
#pragma once

#include "EngineBase.hpp"
#include "SegregationModel.hpp"

namespace segforce {

class VelocityProfileStabilizer : public EngineBase<VelocityProfileStabilizer> {
public:
	static constexpr const char* pyName = "VelocityProfileStabilizer";

	std::string         profile  = "linear"; // linear | exponential | parabolic | table
	double              U        = 0;        // velocity scale [m/s]
	double              H        = NaN;      // gap height [m], > 0 (required by the analytic profiles)
	double              zBottom  = 0;        // z of zeta = 0 [m]
	double              expK     = NaN;      // exponent of the exponential profile [-]
	double              expU0    = NaN;      // u(0)/U of the exponential profile, in (0, 1]
	std::vector<double> zTable, uTable;      // tabulated profile: zeta [m] strictly increasing, u [m/s]
	double              kvTop    = 0.02;     // gain at zeta = H [kg/s], >= 0
	double              kvBottom = 0.02;     // gain at zeta = 0 [kg/s], >= 0
	int                 mask     = -1;       // spheres take part if groupMask & mask

	void action() override;
	void pyRegisterClass(py::object scope) override;
	// Consistency of the attributes; `complete`: also those needed to run (checked at the first step).
	void validate(bool complete) const;

	double velocityAt(double z) const; // imposed u at absolute height z [m/s]
	double gainAt(double z) const;     // k_v at absolute height z [kg/s]

	template <class Archive> void serialize(Archive& ar, unsigned int);

private:
	// The analytic profiles are the model's imposed profiles (segforce::model), so that the stabilizer
	// imposes exactly what the model's imposed-profile prediction assumes.
	bool                   isTable() const;
	model::VelocityProfile analytic() const; // throws BadAttribute
	// u at z from the table (u == nullptr) or from an analytic profile
	double                 velocity(const model::VelocityProfile* u, double z) const;


	// Participating spheres, rebuilt when bodies are added or removed (derived state, not saved).
	std::vector<abi::SphereBody> spheres_;
	std::size_t                  bodySlots_ = 0;
	std::vector<double>          fx_; // scratch: the force on each sphere this step [N]
};

} // namespace segforce

BOOST_CLASS_EXPORT_KEY2(segforce::VelocityProfileStabilizer, "segforce::VelocityProfileStabilizer")
