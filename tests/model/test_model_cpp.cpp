// Unit tests of the segregation-force model library (no YADE, no Python).
#include "SegregationModel.hpp"
#include "../Refusal.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

using namespace segforce::model;

namespace {

constexpr double kRho = 1000.0; // kg/m^3, the paper's particle density
constexpr double kPhi = 0.55;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

bool sameBits(double a, double b) { return (std::isnan(a) && std::isnan(b)) || std::memcmp(&a, &b, sizeof a) == 0; }

} // namespace

// ---------------------------------------------------------------------------------------------- fits

TEST(IntruderFit, ReproducesFootnoteValues)
{
	struct Check {
		double R, fg, fk;
	};
	// Paper footnote, three decimals.
	const Check checks[] = { { 1.5, 2.254, 0.493 },  { 1 / 1.5, 1.176, -0.410 }, { 2.0, 2.343, 0.625 },
		                     { 0.5, 0.677, -0.565 }, { 3.0, 2.154, 0.588 },      { 1 / 3.0, 0.019, -0.680 } };
	for (const Check& c : checks) {
		EXPECT_NEAR(fk(c.R), c.fk, 0.5e-3) << "f^k(" << c.R << ")";
		// The printed constants give f^g(3) = 2.15456, which rounds to 2.155; the paper prints 2.154 (computed
		// with unrounded constants, presumably). Every other value rounds to the printed one.
		const double tol = c.R == 3.0 ? 1e-3 : 0.5e-3;
		EXPECT_NEAR(fg(c.R), c.fg, tol) << "f^g(" << c.R << ")";
	}
}

TEST(IntruderFit, KinematicCoefficientVanishesForEqualSizesAndMonodisperseIsNeutral)
{
	EXPECT_EQ(fk(1.0), 0.0);
	// A monodisperse bed under lithostatic pressure is about neutrally buoyant: f^g(1) phi ~ 1.
	EXPECT_NEAR(fg(1.0) * kPhi, 1.0, 0.01);
}

TEST(IntruderFit, ConstantsCanBeOverridden)
{
	IntruderFit fit;
	fit.c1g = 0.0;
	fit.c2g = 0.0;
	EXPECT_EQ(fg(2.0, fit), 1.0);
	fit.c2k = 0.0;
	EXPECT_DOUBLE_EQ(fk(2.0, fit), 0.19 * std::tanh(1.0 / 0.59));
	fit.R1g = 0.0;
	EXPECT_NE(refusalOf([&] { fg(2.0, fit); }).find("R1g"), std::string::npos);
}

// ------------------------------------------------------------------------------------- intruder force

TEST(IntruderForce, GravityAndKinematicTerms)
{
	const double        R = 2.0, dpdz = -kRho * kPhi * kStandardGravity, p = 800.0, gdot = 50.0, dgdz = 400.0;
	const IntruderForce f = intruderForce(R, dpdz, p, gdot, dgdz, kRho);
	EXPECT_DOUBLE_EQ(f.gravity, fg(R) * kPhi);
	EXPECT_DOUBLE_EQ(f.kinematic, fk(R) * p / gdot * dgdz / (kRho * kStandardGravity));
	EXPECT_EQ(f.total, f.gravity + f.kinematic);
	EXPECT_EQ(f.flags, 0);
	// Uniform shear: no kinematic force, whatever gdot.
	EXPECT_EQ(intruderForce(R, dpdz, p, 1e-300, 0.0, kRho).kinematic, 0.0);
	// Reversing the shear direction (gdot and dgdz both change sign) leaves the force unchanged.
	EXPECT_EQ(intruderForce(R, dpdz, p, -gdot, -dgdz, kRho).total, f.total);
}

TEST(IntruderForce, ZeroShearRateIsFlaggedNotSilent)
{
	const IntruderForce f = intruderForce(2.0, 0.0, 1000.0, 0.0, -100.0, kRho);
	EXPECT_TRUE(std::isnan(f.kinematic));
	EXPECT_TRUE(std::isnan(f.total));
	EXPECT_EQ(f.flags, kZeroShearRate);
	EXPECT_TRUE(std::isfinite(f.gravity));
	// gdot -> 0: finite and growing like 1/gdot until it overflows, which is flagged too.
	const double k1 = intruderForce(2.0, 0.0, 1000.0, 1e-3, -100.0, kRho).kinematic;
	const double k2 = intruderForce(2.0, 0.0, 1000.0, 1e-6, -100.0, kRho).kinematic;
	EXPECT_NEAR(k2 / k1, 1e3, 1e-9);
	const IntruderForce o = intruderForce(2.0, 0.0, 1e300, 1e-300, -1e10, kRho);
	EXPECT_EQ(o.flags, kOverflow);
	EXPECT_TRUE(std::isnan(o.total));
}

TEST(IntruderForce, OptionalShearRateFloor)
{
	const double        gdotMin = 2.0;
	const IntruderForce r       = intruderForce(2.0, 0.0, 1000.0, 0.0, -100.0, kRho, kStandardGravity, {}, gdotMin);
	EXPECT_EQ(r.flags, kRegularized);
	EXPECT_EQ(r.total, intruderForce(2.0, 0.0, 1000.0, gdotMin, -100.0, kRho).total);
	EXPECT_EQ(intruderForce(2.0, 0.0, 1000.0, -0.5, -100.0, kRho, kStandardGravity, {}, gdotMin).total,
	          intruderForce(2.0, 0.0, 1000.0, -gdotMin, -100.0, kRho).total);
	// Above the floor nothing changes.
	const IntruderForce above = intruderForce(2.0, 0.0, 1000.0, 3.0, -100.0, kRho, kStandardGravity, {}, gdotMin);
	EXPECT_EQ(above.flags, 0);
	EXPECT_EQ(above.total, intruderForce(2.0, 0.0, 1000.0, 3.0, -100.0, kRho).total);
}

TEST(IntruderForce, BadInputNamesTheArgument)
{
	EXPECT_NE(refusalOf([] { intruderForce(0.0, 0, 1, 1, 0, kRho); }).find("R must be"),
	          std::string::npos);
	EXPECT_NE(refusalOf([] { intruderForce(-2.0, 0, 1, 1, 0, kRho); }).find("R must be"),
	          std::string::npos);
	EXPECT_NE(refusalOf([] { intruderForce(2.0, 0, -1, 1, 0, kRho); }).find("p must be"),
	          std::string::npos);
	EXPECT_NE(refusalOf([] { intruderForce(2.0, 0, 1, kNaN, 0, kRho); }).find("gdot must be"),
	          std::string::npos);
	EXPECT_NE(refusalOf([] { intruderForce(2.0, 0, 1, 1, 0, 0.0); }).find("rho must be"),
	          std::string::npos);
	const double      R[] = { 2.0, 1.5, -1.0 };
	double            g[3], k[3], t[3];
	std::uint8_t      fl[3];
	const double      one = 1.0, zero = 0.0;
	const std::string msg = refusalOf([&] {
		intruderForceArray(3, { R, 1 }, { &zero, 0 }, { &one, 0 }, { &one, 0 }, { &zero, 0 }, { &kRho, 0 },
		                   { &kStandardGravity, 0 }, { &zero, 0 }, {}, g, k, t, fl);
	});
	EXPECT_NE(msg.find("R must be"), std::string::npos) << msg;
	EXPECT_NE(msg.find("at index 2"), std::string::npos) << msg;
}

// -------------------------------------------------------------------------------------- mixture model

TEST(MixtureForce, ExactLimitsAtPureSpecies)
{
	const double       Fl0 = 1.289, Fs0 = 0.372, cosTheta = 1.0;
	const MixtureForce intruderLarge = mixtureForce(Fl0, Fs0, 0.0, cosTheta);
	EXPECT_EQ(intruderLarge.large, Fl0);
	EXPECT_EQ(intruderLarge.small, cosTheta);
	const MixtureForce intruderSmall = mixtureForce(Fl0, Fs0, 1.0, cosTheta);
	EXPECT_EQ(intruderSmall.large, cosTheta);
	EXPECT_EQ(intruderSmall.small, Fs0);
	EXPECT_EQ(intruderLarge.flags, 0);
	// No gravity along z (flow b): limits about 0.
	const MixtureForce g0 = mixtureForce(0.3, -0.4, 0.0, 0.0);
	EXPECT_EQ(g0.large, 0.3);
	EXPECT_EQ(g0.small, 0.0);
}

TEST(MixtureForce, ContinuousApproachingThePureSpecies)
{
	const double Fl0 = 1.289, Fs0 = 0.372, cosTheta = 1.0;
	double       previousL = kInf, previousS = kInf;
	for (int k = 1; k <= 300; ++k) {
		const MixtureForce m  = mixtureForce(Fl0, Fs0, std::pow(10.0, -k), cosTheta);
		const double       dl = std::fabs(m.large - Fl0), ds = std::fabs(m.small - cosTheta);
		EXPECT_LE(dl, previousL + 4e-16) << k; // monotonic down to rounding
		EXPECT_LE(ds, previousS) << k;
		previousL = dl, previousS = ds;
	}
	EXPECT_LE(previousL, 4e-16);
	EXPECT_LE(previousS, 1e-290);
	previousL = previousS = kInf;
	for (int k = 1; k <= 52; ++k) {
		const MixtureForce m  = mixtureForce(Fl0, Fs0, 1.0 - std::ldexp(1.0, -k), cosTheta);
		const double       dl = std::fabs(m.large - cosTheta), ds = std::fabs(m.small - Fs0);
		EXPECT_LE(dl, previousL) << k;
		EXPECT_LE(ds, previousS + 4e-16) << k;
		previousL = dl, previousS = ds;
	}
	EXPECT_LE(previousL, 1e-15);
	EXPECT_LE(previousS, 1e-15);
}

TEST(MixtureForce, FiniteWhenTheLargeIntruderForceEqualsTheWeight)
{
	// F_l0 = cos_theta: A = (cos_theta - F_s0)/0 is infinite, the forces are not.
	for (double cl : { 0.0, 1e-300, 0.2, 0.5, 0.999, 1.0 }) {
		const MixtureForce m = mixtureForce(1.0, 0.4, cl, 1.0);
		EXPECT_TRUE(std::isfinite(m.large) && std::isfinite(m.small)) << cl;
		EXPECT_EQ(m.large, 1.0) << cl;
		if (cl < 1.0) {
			EXPECT_EQ(m.small, 1.0) << cl;
		}
	}
	EXPECT_EQ(mixtureForce(1.0, 0.4, 1.0, 1.0).small, 0.4); // the small-intruder limit still holds
	// Approaching it from both sides: F_l - cos_theta -> 0 like |a|, with A's sign.
	for (int k = 1; k <= 15; ++k) {
		const double       a  = std::pow(10.0, -k);
		const MixtureForce up = mixtureForce(1.0 + a, 0.4, 0.5, 1.0), down = mixtureForce(1.0 - a, 0.4, 0.5, 1.0);
		// A = 0.6/a at c_l = 0.5; A < 0 below: F_l = cos_theta + a tanh(-0.6/a) = cos_theta + a tanh(0.6/a).
		EXPECT_NEAR(up.large, 1.0 + a * std::tanh(0.6 / a), 4e-16) << k;
		EXPECT_NEAR(down.large, 1.0 + a * std::tanh(0.6 / a), 4e-16) << k;
		EXPECT_EQ(down.flags, kNegativeA);
	}
	// Both intruder forces at the weight (0/0 in the paper's A): no segregation force at all.
	const MixtureForce both = mixtureForce(1.0, 1.0, 0.3, 1.0);
	EXPECT_EQ(both.large, 1.0);
	EXPECT_EQ(both.small, 1.0);
}

TEST(MixtureForce, SumRuleOverRandomDraws)
{
	std::mt19937_64                        rng(20240611);
	std::uniform_real_distribution<double> uR(1.05, 5.0), uc(0.0, 1.0), uK(-3.0, 3.0), uG(0.0, 1.0);
	double                                 worst = 0;
	for (int i = 0; i < 100000; ++i) {
		// Realistic intruder forces: lithostatic gravity term scaled by cos_theta plus a kinematic term.
		const double       R = uR(rng), cosTheta = uG(rng), K = uK(rng), cl = uc(rng);
		const double       Fl0   = fg(R) * kPhi * cosTheta + fk(R) * K;
		const double       Fs0   = fg(1 / R) * kPhi * cosTheta + fk(1 / R) * K;
		const MixtureForce m     = mixtureForce(Fl0, Fs0, cl, cosTheta);
		const double       cs    = 1.0 - cl;
		const double       sum   = cl * m.large + cs * m.small;
		const double       scale = std::fabs(cosTheta) + cl * std::fabs(m.large) + cs * std::fabs(m.small);
		worst                    = std::max(worst, std::fabs(sum - cosTheta) / scale);
	}
	EXPECT_LE(worst, 1e-12);
	EXPECT_LE(worst, 1e-15); // in fact a few ulp
}

TEST(MixtureForce, NegativeAFlagAndIntervalOfK)
{
	// Lithostatic pressure (dp/dz = -rho phi g0), R = 2, cos_theta = 1: A < 0 for -1.11 < K < -0.46 where
	// K = (p/gdot)(dgdz)/(rho g0).
	const double dpdz = -kRho * kPhi * kStandardGravity, p = 1000.0, gdot = 1.0;
	auto         flagsAt = [&](double K) {
        const double dgdz = K * kRho * kStandardGravity / p * gdot;
        const double Fl0  = intruderForce(2.0, dpdz, p, gdot, dgdz, kRho).total;
        const double Fs0  = intruderForce(0.5, dpdz, p, gdot, dgdz, kRho).total;
        return mixtureForce(Fl0, Fs0, 0.5, 1.0).flags;
	};
	// Ends of the interval, where F_l0 = 1 and F_s0 = 1.
	const double Ka = -(fg(2.0) * kPhi - 1.0) / fk(2.0);
	const double Kb = (1.0 - fg(0.5) * kPhi) / fk(0.5);
	EXPECT_NEAR(Ka, -0.46, 0.005);
	EXPECT_NEAR(Kb, -1.11, 0.005);
	for (double K = -3.0; K <= 3.0; K += 0.01) {
		const bool inside = K > Kb + 1e-9 && K < Ka - 1e-9, outside = K < Kb - 1e-9 || K > Ka + 1e-9;
		if (inside) {
			EXPECT_EQ(flagsAt(K), kNegativeA) << K;
		}
		if (outside) {
			EXPECT_EQ(flagsAt(K), 0) << K;
		}
	}
	// Evaluated as written: with A < 0 the large species tends to 2 cos_theta - F_l0 as c_l -> 0.
	const MixtureForce m = mixtureForce(0.9, 0.5, 0.0, 1.0);
	EXPECT_EQ(m.flags, kNegativeA);
	EXPECT_DOUBLE_EQ(m.large, 1.1);
	EXPECT_NEAR(mixtureForce(0.9, 0.5, 1e-9, 1.0).large, 1.1, 1e-12);
}

TEST(MixtureForce, BadInputNamesTheArgument)
{
	EXPECT_NE(refusalOf([] { mixtureForce(1, 0, 1.5, 1); }).find("cl must be"), std::string::npos);
	EXPECT_NE(refusalOf([] { mixtureForce(1, 0, -0.1, 1); }).find("cl must be"), std::string::npos);
	EXPECT_NE(refusalOf([] { mixtureForce(kNaN, 0, 0.5, 1); }).find("Fl0 must be"), std::string::npos);
	EXPECT_NE(refusalOf([] { mixtureForce(1, 0, 0.5, kInf); }).find("cos_theta"), std::string::npos);
}

TEST(TanhRatio, SeriesAndDirectFormAgree)
{
	EXPECT_EQ(tanhRatio(0.0), 1.0);
	EXPECT_EQ(tanhRatio(kInf), 0.0);
	EXPECT_EQ(tanhRatio(-kInf), 0.0);
	const double below = std::nextafter(0.01, 0.0);
	EXPECT_NEAR(tanhRatio(below), std::tanh(0.01) / 0.01, 4e-16);
	EXPECT_EQ(tanhRatio(-0.3), tanhRatio(0.3));
}

// ------------------------------------------------------------------------- inertial number, sigma_F

TEST(InertialNumber, Definition)
{
	const double dBar = 0.5 * 4e-3 + 0.5 * 2e-3;
	EXPECT_DOUBLE_EQ(inertialNumber(100.0, 1000.0, kRho, dBar), 100.0 * dBar / 1.0);
	EXPECT_EQ(inertialNumber(-100.0, 1000.0, kRho, dBar), inertialNumber(100.0, 1000.0, kRho, dBar));
	EXPECT_EQ(inertialNumber(100.0, 0.0, kRho, dBar), kInf);
}

TEST(RelativeUncertainty, PaperFormula)
{
	const double rel = relativeUncertainty(1000.0, 10.0, 0.4, 0.02, 0.03, 50.0, 5.0);
	EXPECT_DOUBLE_EQ(rel, std::sqrt(2 * 1e-4 + 0.0025 + 0.0025 + 0.01));
	EXPECT_EQ(relativeUncertainty(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 0.0);
	EXPECT_EQ(relativeUncertainty(1000.0, 0.0, 0.0, 0.01, 0.0, 1.0, 0.0), kInf);
}

// ---------------------------------------------------------------------------------- finite differences

TEST(Gradient, CentralInsideOneSidedAtTheEdges)
{
	const std::vector<double> z { 0.0, 0.1, 0.3, 0.4, 0.7 };
	std::vector<double>       f;
	for (double zi : z)
		f.push_back(3.0 * zi * zi);
	const std::vector<double> d = gradient(f, z);
	EXPECT_DOUBLE_EQ(d.front(), (f[1] - f[0]) / 0.1);
	EXPECT_DOUBLE_EQ(d.back(), (f[4] - f[3]) / 0.3);
	for (std::size_t i = 1; i + 1 < z.size(); ++i) // the 3-point formula is exact for a parabola
		EXPECT_NEAR(d[i], 6.0 * z[i], 1e-13) << i;
	// Uniform spacing uses (f[i+1] - f[i-1]) / (2 dz), as numpy does.
	const std::vector<double> zu { 0.0, 0.5, 1.0, 1.5 }, fu { 1.0, 2.0, 5.0, 3.0 };
	const std::vector<double> du = gradient(fu, zu);
	EXPECT_EQ(du[1], (5.0 - 1.0) / (2.0 * 0.5));
	EXPECT_EQ(du[3], (3.0 - 5.0) / 0.5);
	// Decreasing z works too; non-monotonic z and a single point do not.
	EXPECT_DOUBLE_EQ(gradient({ 1.0, 2.0 }, { 1.0, 0.0 })[0], -1.0);
	EXPECT_NE(refusalOf([] {
		          gradient({ 1.0, 2.0, 3.0 }, { 0.0, 1.0, 1.0 });
	          }).find("z must be"),
	          std::string::npos);
	EXPECT_NE(refusalOf([] { gradient({ 1.0 }, { 0.0 }); }).find("at least 2"), std::string::npos);
}

// ---------------------------------------------------------------------------------- imposed profiles

TEST(ImposedProfiles, VelocityShearRateAndItsGradient)
{
	const double U = 20.0, H = 0.2;
	const auto   lin = VelocityProfile::linear(U, H);
	EXPECT_DOUBLE_EQ(lin.velocity(H), U);
	EXPECT_DOUBLE_EQ(lin.shearRate(0.05), U / H);
	EXPECT_EQ(lin.shearRateGradient(0.05), 0.0);

	const auto ex = VelocityProfile::exponentialWithSlip(U, H, 0.1);
	EXPECT_DOUBLE_EQ(ex.k, std::log(10.0));
	EXPECT_DOUBLE_EQ(ex.velocity(0.0), 0.1 * U);
	EXPECT_DOUBLE_EQ(ex.velocity(H), U);
	// (1/gdot) dgdz = k/H everywhere: the depth-independent kinematic force of flow b.
	for (double z : { 0.0, 0.07, 0.2 })
		EXPECT_DOUBLE_EQ(ex.shearRateGradient(z) / ex.shearRate(z), ex.k / H);

	const auto par = VelocityProfile::parabolic(U, H);
	EXPECT_DOUBLE_EQ(par.velocity(H / 2), U);
	EXPECT_EQ(par.shearRate(H / 2), 0.0);
	EXPECT_DOUBLE_EQ(par.shearRateGradient(0.03), -8.0 * U / (H * H));
	// Analytic derivatives against central differences.
	for (const VelocityProfile& v : { lin, ex, par }) {
		const double z = 0.061, h = 1e-6;
		EXPECT_NEAR(v.shearRate(z), (v.velocity(z + h) - v.velocity(z - h)) / (2 * h), 1e-5);
		EXPECT_NEAR(v.shearRateGradient(z), (v.shearRate(z + h) - v.shearRate(z - h)) / (2 * h), 1e-3);
	}
}

TEST(ImposedProfiles, LithostaticPressure)
{
	const double              H = 0.2, P0 = 0.5 * kRho * kPhi * kStandardGravity * H;
	const LithostaticPressure litho { P0, H, kRho };
	EXPECT_DOUBLE_EQ(litho.pressure(H), P0);
	EXPECT_DOUBLE_EQ(litho.pressure(0.0), 3.0 * P0); // the paper: from P0 at the top to 3 P0 at the bottom
	EXPECT_DOUBLE_EQ(litho.gradient(), -kRho * kPhi * kStandardGravity);
	const LithostaticPressure bad { P0, H, kRho, 1.5 };
	EXPECT_NE(refusalOf([&] { bad.pressure(0.0); }).find("phi"), std::string::npos);
}

// ----------------------------------------------------------------------------------------- profiles

namespace {
struct Profile {
	std::vector<double>       z, p, gdot, dpdz, dgdz, Fl, Fs, Fl0, Fs0, sl, ss, I, dpdzOut, dgdzOut;
	std::vector<std::uint8_t> flags;
	ProfileInput              in;
	ProfileOutput             out;

	Profile(std::size_t n, double H)
	{
		for (std::size_t i = 0; i < n; ++i)
			z.push_back(H * (static_cast<double>(i) + 0.5) / static_cast<double>(n));
		for (auto* v : { &Fl, &Fs, &Fl0, &Fs0, &sl, &ss, &I, &dpdzOut, &dgdzOut })
			v->assign(n, kNaN);
		flags.assign(n, 0xff);
		in.n = n;
		in.z = z.data();
		out  = ProfileOutput { Fl.data(), Fs.data(), Fl0.data(),     Fs0.data(),     sl.data(),
                              ss.data(), I.data(),  dpdzOut.data(), dgdzOut.data(), flags.data() };
	}
	void fill(const VelocityProfile& v, const LithostaticPressure* litho, double uniformP)
	{
		for (double zi : z) {
			gdot.push_back(v.shearRate(zi));
			dgdz.push_back(v.shearRateGradient(zi));
			p.push_back(litho ? litho->pressure(zi) : uniformP);
			dpdz.push_back(litho ? litho->gradient() : 0.0);
		}
		in.p    = { p.data(), 1 };
		in.gdot = { gdot.data(), 1 };
	}
};
constexpr double kHalf = 0.5;
} // namespace

TEST(PredictProfile, ControlledFlowsQualitatively)
{
	const double              H = 0.2, U = 20.0, P0 = 0.5 * kRho * kPhi * kStandardGravity * H;
	const LithostaticPressure litho { P0, H, kRho };

	// (a) linear shear with gravity: depth-independent F_l > 1 > F_s, sum rule about 1.
	Profile a(20, H);
	a.fill(VelocityProfile::linear(U, H), &litho, 0.0);
	a.in.cl = { &kHalf, 0 };
	predictProfile(a.in, a.out);
	for (std::size_t i = 0; i < a.z.size(); ++i) {
		EXPECT_EQ(a.flags[i], 0);
		EXPECT_NEAR(a.Fl[i], a.Fl[0], 1e-9);
		EXPECT_GT(a.Fl[i], 1.0);
		EXPECT_LT(a.Fs[i], 1.0);
		EXPECT_NEAR(0.5 * a.Fl[i] + 0.5 * a.Fs[i], 1.0, 1e-14);
		EXPECT_NEAR(a.Fl0[i], fg(2.0) * kPhi, 1e-13); // dp/dz by finite differences of p
	}

	// (b) exponential, g = 0, uniform pressure: depth-independent F_l > 0 > F_s.
	Profile b(20, H);
	b.fill(VelocityProfile::exponentialWithSlip(U, H, 0.1), nullptr, 0.61 * kRho * kPhi * kStandardGravity * H);
	b.in.cl       = { &kHalf, 0 };
	b.in.cosTheta = 0.0;
	b.in.dgdz     = { b.dgdz.data(), 1 }; // analytic gradient of the imposed profile
	predictProfile(b.in, b.out);
	for (std::size_t i = 0; i < b.z.size(); ++i) {
		EXPECT_GT(b.Fl[i], 0.0);
		EXPECT_LT(b.Fs[i], 0.0);
		EXPECT_NEAR(b.Fl[i], b.Fl[0], 1e-12);
		EXPECT_NEAR(0.5 * b.Fl[i] + 0.5 * b.Fs[i], 0.0, 1e-15);
	}

	// (c) parabolic, g = 0: F changes sign at z = H/2, where gdot = 0 is flagged.
	Profile c(21, H);
	c.z[10] = H / 2;
	c.fill(VelocityProfile::parabolic(U, H), nullptr, 0.73 * kRho * kPhi * kStandardGravity * H);
	c.in.cl       = { &kHalf, 0 };
	c.in.cosTheta = 0.0;
	c.in.dgdz     = { c.dgdz.data(), 1 };
	predictProfile(c.in, c.out);
	EXPECT_EQ(c.gdot[10], 0.0);
	EXPECT_EQ(c.flags[10], kZeroShearRate);
	EXPECT_TRUE(std::isnan(c.Fl[10]));
	EXPECT_LT(c.Fl[9] * c.Fl[11], 0.0);
	for (std::size_t i = 0; i < c.z.size(); ++i)
		if (i != 10) {
			EXPECT_EQ(c.flags[i], 0) << i;
		}

	// Regularized by a minimum inertial number, the mid-plane point is finite and flagged as such.
	c.in.minInertialNumber = 1e-3;
	predictProfile(c.in, c.out);
	EXPECT_EQ(c.flags[10], kRegularized);
	EXPECT_TRUE(std::isfinite(c.Fl[10]));
	EXPECT_EQ(c.I[10], 0.0);
}

TEST(PredictProfile, FiniteDifferencesAndUncertaintyBands)
{
	const double              H = 0.2, U = 20.0, P0 = 0.5 * kRho * kPhi * kStandardGravity * H;
	const LithostaticPressure litho { P0, H, kRho };
	Profile                   d(40, H);
	d.fill(VelocityProfile::exponentialWithSlip(U, H, 0.1), &litho, 0.0);
	d.in.cl             = { &kHalf, 0 };
	const double sigmaP = 5.0, sigmaCl = 0.02;
	d.in.sigmaP  = { &sigmaP, 0 };
	d.in.sigmaCl = { &sigmaCl, 0 }; // sigma_cs defaults to sigma_cl
	predictProfile(d.in, d.out);
	const std::vector<double> expectDg = gradient(d.gdot, d.z);
	for (std::size_t i = 0; i < d.z.size(); ++i) {
		EXPECT_NEAR(d.dpdzOut[i], litho.gradient(), 1e-10); // finite differences of a linear p
		EXPECT_EQ(d.dgdzOut[i], expectDg[i]);
		const double rel = std::sqrt(2 * std::pow(sigmaP / d.p[i], 2) + 2 * std::pow(sigmaCl / 0.5, 2));
		EXPECT_DOUBLE_EQ(d.sl[i], std::fabs(d.Fl[i]) * rel);
		EXPECT_DOUBLE_EQ(d.ss[i], std::fabs(d.Fs[i]) * rel);
		EXPECT_DOUBLE_EQ(d.I[i], d.gdot[i] * 3e-3 / std::sqrt(d.p[i] / kRho));
	}
}

// ------------------------------------------------------------------------------- C++ vs Python

// Driven by tests/model/test_model.py: it writes its inputs and Python's outputs as hexadecimal floats to the
// file named by SEGFORCE_MODEL_CROSSCHECK; here the C++ library recomputes them and must agree to the bit.
TEST(CrossCheck, PythonResultsAreTheLibrarys)
{
	const char* path = std::getenv("SEGFORCE_MODEL_CROSSCHECK");
	if (!path) GTEST_SKIP() << "run by test_model.py";
	std::ifstream file(path);
	ASSERT_TRUE(file) << path;
	std::string line;
	int         checked = 0;
	while (std::getline(file, line)) {
		std::istringstream  words(line);
		std::string         kind, w;
		std::vector<double> v;
		words >> kind;
		while (words >> w)
			v.push_back(std::strtod(w.c_str(), nullptr));
		if (kind == "mixture") { // Fl0 Fs0 cl cos_theta | Fl Fs flags
			ASSERT_EQ(v.size(), 7u);
			const MixtureForce m = mixtureForce(v[0], v[1], v[2], v[3]);
			EXPECT_TRUE(sameBits(m.large, v[4]) && sameBits(m.small, v[5]) && m.flags == v[6]) << line;
		} else if (kind == "intruder") { // R dpdz p gdot dgdz rho g0 gdot_min | gravity kinematic total flags
			ASSERT_EQ(v.size(), 12u);
			const IntruderForce f = intruderForce(v[0], v[1], v[2], v[3], v[4], v[5], v[6], {}, v[7]);
			EXPECT_TRUE(sameBits(f.gravity, v[8]) && sameBits(f.kinematic, v[9]) && sameBits(f.total, v[10])
			            && f.flags == v[11])
			        << line;
		} else if (kind == "fit") { // R | fg fk
			ASSERT_EQ(v.size(), 3u);
			EXPECT_TRUE(sameBits(fg(v[0]), v[1]) && sameBits(fk(v[0]), v[2])) << line;
		} else if (kind == "profile") { // n R d_l rho cos_theta | n x (z p gdot cl) | n x (Fl Fs Fl0 Fs0 sl ss I flags)
			const std::size_t n = static_cast<std::size_t>(v.at(0));
			ASSERT_EQ(v.size(), 5 + 12 * n);
			std::vector<double> z(n), p(n), gdot(n), cl(n);
			for (std::size_t i = 0; i < n; ++i)
				z[i] = v[5 + 4 * i], p[i] = v[6 + 4 * i], gdot[i] = v[7 + 4 * i], cl[i] = v[8 + 4 * i];
			Profile prof(n, 1.0);
			prof.z           = z;
			prof.in.z        = prof.z.data();
			prof.in.p        = { p.data(), 1 };
			prof.in.gdot     = { gdot.data(), 1 };
			prof.in.cl       = { cl.data(), 1 };
			prof.in.R        = v[1];
			prof.in.dLarge   = v[2];
			prof.in.rho      = v[3];
			prof.in.cosTheta = v[4];
			predictProfile(prof.in, prof.out);
			const std::size_t o = 5 + 4 * n;
			for (std::size_t i = 0; i < n; ++i) {
				const double* e = &v[o + 8 * i];
				EXPECT_TRUE(sameBits(prof.Fl[i], e[0]) && sameBits(prof.Fs[i], e[1]) && sameBits(prof.Fl0[i], e[2])
				            && sameBits(prof.Fs0[i], e[3]) && sameBits(prof.sl[i], e[4]) && sameBits(prof.ss[i], e[5])
				            && sameBits(prof.I[i], e[6]) && prof.flags[i] == e[7])
				        << "profile point " << i;
			}
		} else {
			continue;
		}
		++checked;
	}
	EXPECT_GT(checked, 0);
	std::printf("cross-checked %d records\n", checked);
}
