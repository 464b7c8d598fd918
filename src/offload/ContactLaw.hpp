// ContactLaw.hpp: the arithmetic of one contact, shared verbatim by the CPU reference and the CUDA kernels.
//
// Sphere-sphere contacts reproduce, operation by operation and in the same order, what YADE 2023.02a
// (Debian's yade-double) computes for a scene configured with Ig2_Sphere_Sphere_ScGeom,
// Ip2_ViscElMat_ViscElMat_ViscElPhys and Law2_ScGeom_ViscElPhys_Basic (interactionDetectionFactor 1, no
// moment resistance, unsheared periodic cell): the linear spring-dashpot of Pournin et al. (2001) with
// stiffnesses from the collision time tc and restitutions en, et, and Coulomb friction on an elastic
// tangential force that is kept per contact and rotated with the contact normal as ScGeom::rotate does.
// Same order means same bits: Eigen 3.4 (with which YADE was built, unvectorized) sums the three terms of a
// dot product as x + (y + z), and YADE's x86-64 binary never fuses a*b+c. Everything including this
// header must therefore be compiled without contraction into fused multiply-adds (-ffp-contract=off;
// nvcc --fmad=false) and without -ffast-math. Transcendental functions (log, tan) are evaluated once on
// the host (ViscElConstants::fromViscEl) so that the GPU never needs its own, differently rounded, libm.
//
// Plane walls (smooth or frictional z-planes) use the same spring-dashpot with the wall as a body of
// infinite mass by default; the formula is written out at planeStep() and in src/offload/README.md.
#pragma once

#include "HostDevice.hpp"
#include "WallLaws.hpp"

#include <cmath>

namespace segforce { namespace offload {

// ---- 3-vectors with Eigen's arithmetic -------------------------------------------------------------
struct V3 {
	double x, y, z;
};

SEGFORCE_HD V3     operator+(const V3& a, const V3& b) { return { a.x + b.x, a.y + b.y, a.z + b.z }; }
SEGFORCE_HD V3     operator-(const V3& a, const V3& b) { return { a.x - b.x, a.y - b.y, a.z - b.z }; }
SEGFORCE_HD V3     operator-(const V3& a) { return { -a.x, -a.y, -a.z }; }
SEGFORCE_HD V3     operator*(double s, const V3& a) { return { s * a.x, s * a.y, s * a.z }; }
SEGFORCE_HD V3     operator*(const V3& a, double s) { return { a.x * s, a.y * s, a.z * s }; }
SEGFORCE_HD V3     operator/(const V3& a, double s) { return { a.x / s, a.y / s, a.z / s }; }
SEGFORCE_HD double dot(const V3& a, const V3& b) { return a.x * b.x + (a.y * b.y + a.z * b.z); } // Eigen's order
SEGFORCE_HD double squaredNorm(const V3& a) { return dot(a, a); }
SEGFORCE_HD V3     cross(const V3& a, const V3& b) { return { a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x }; }
SEGFORCE_HD V3     zero3() { return { 0., 0., 0. }; }

// ---- contact law constants ---------------------------------------------------------------------------
// The factors of Ip2_ViscElMat_ViscElMat_ViscElPhys per unit reduced mass. YADE builds each contact's
// stiffness as two "half-contact" values kn1 = kn2 = knFactor * massR * 2 put in series,
// kn = 1/(1/kn1 + 1/kn2), i.e. kn = massR (pi^2 + ln^2 en)/tc^2 up to rounding; we keep its steps.
struct ViscElConstants {
	double knFactor = 0, cnFactor = 0, ksFactor = 0, csFactor = 0;
	double tan2Friction = 0; // tan(frictionAngle)^2, the square of Coulomb's coefficient

	// tc [s] > 0, en, et in (0, 1], frictionAngle [rad] >= 0. Host only (std::log, std::tan); defined in
	// CpuContactSystem.cpp, which is compiled without floating-point contraction.
	static ViscElConstants fromViscEl(double tc, double en, double et, double frictionAngle);
};

// YADE's contactParameterCalculation: two half-contact values in series (0 means "absent").
SEGFORCE_HD double inSeries(double l1, double l2)
{
	const double a = (l1 != 0 ? 1 / l1 : 0) + (l2 != 0 ? 1 / l2 : 0);
	return a != 0 ? 1 / a : 0;
}

struct PairStiffness {
	double kn, cn, ks, cs;
};

// Stiffness and damping of a contact between masses m1, m2 [kg]; a massless body takes its partner's mass,
// as in YADE (so a sphere against a massless one has m_eff = m/2; a fixed body keeps its own mass).
SEGFORCE_HD PairStiffness pairStiffness(const ViscElConstants& c, double m1, double m2)
{
	if (m1 == 0.0 && m2 > 0.0) m1 = m2;
	else if (m2 == 0.0 && m1 > 0.0)
		m2 = m1;
	const double massR = m1 * m2 / (m1 + m2);
	const double kn1   = c.knFactor * massR * 2;
	double       cn1   = c.cnFactor * massR * 2;
	const double ks1   = c.ksFactor * massR * 2;
	double       cs1   = c.csFactor * massR * 2;
	if (fabs(cn1) <= 1e-20) cn1 = 0; // Mathr::ZERO_TOLERANCE
	if (fabs(cs1) <= 1e-20) cs1 = 0;
	return { inSeries(kn1, kn1), inSeries(cn1, cn1), inSeries(ks1, ks1), inSeries(cs1, cs1) };
}

// ---- sphere-sphere -----------------------------------------------------------------------------------
// What one sphere contributes to a contact.
struct SphereKin {
	V3     pos, vel, angVel; // [m, m/s, rad/s]; pos unwrapped, as YADE's State keeps it
	double radius, mass;     // [m, kg]
};

// What a contact keeps from one step to the next (YADE: ScGeom::normal and ViscElPhys::shearForce).
struct PairHistory {
	V3 shear;  // elastic tangential force on body 2 [N]
	V3 normal; // unit normal from body 1 to body 2 at the last step
};

struct PairForces {
	V3     force;            // on body 2 [N]; body 1 gets -force
	V3     torque1, torque2; // [N m]
	double normalF;          // normal force magnitude [N] >= 0: ViscElPhys::normalForce = normalF * normal
	double penetration;      // [m]
};

// Whether a pair that was not in contact stays apart: YADE's fast distance check (interactionDetectionFactor 1), the
// first test of pairStep, from the positions and radii alone (the CPU path runs it on a compact copy of them).
SEGFORCE_HD bool staysApart(const V3& pos1, double r1, const V3& pos2, double r2, const V3& shift2)
{
	const double reach = r1 + r2;
	return reach * reach - squaredNorm((pos2 + shift2) - pos1) < 0;
}

// One step of a candidate pair; b1 has the lower body id, shift2 is added to b2's position (YADE's cellDist
// times the cell size). `wasInContact`: the pair was in contact at the previous step, `h` then holds that
// contact's history. Returns whether the pair is in contact after this step (then `out` holds its forces).
// Mirrors Ig2_Sphere_Sphere_ScGeom::go + ScGeom::precompute (geometry), then computeForceTorqueViscEl.
SEGFORCE_HD bool pairStep(const ViscElConstants& c, double dt, const SphereKin& b1, const SphereKin& b2, const V3& shift2,
                          bool wasInContact, PairHistory& h, PairForces& out)
{
	if (!wasInContact && staysApart(b1.pos, b1.radius, b2.pos, b2.radius, shift2)) return false; // not real yet
	V3 normal = (b2.pos + shift2) - b1.pos;
	const double norm = sqrt(squaredNorm(normal));
	normal            = normal / norm;
	const double pd   = b1.radius + b2.radius - norm;
	const V3     cp   = b1.pos + (b1.radius - 0.5 * pd) * normal;
	V3           orthonormalAxis = zero3(), twistAxis = zero3();
	if (wasInContact) { // rotation of the tangent plane since the last step
		orthonormalAxis    = cross(h.normal, normal);
		const double angle = dt * 0.5 * dot(h.normal, b1.angVel + b2.angVel);
		twistAxis          = angle * h.normal;
	}
	h.normal = normal;
	if (pd < 0) return false; // the law erases the contact (a new one starts with no history)

	V3 shear = wasInContact ? h.shear : zero3(); // a fresh contact starts with no tangential force
	shear    = shear - cross(shear, orthonormalAxis);
	shear    = shear - cross(shear, twistAxis);

	const V3     c1x              = cp - b1.pos;
	const V3     c2x              = cp - b2.pos - shift2;
	const V3     relativeVelocity = (b1.vel + cross(b1.angVel, c1x)) - (b2.vel + cross(b2.angVel, c2x)) + zero3(); // + shiftVel (0: no velGrad)
	const double normalVelocity   = dot(normal, relativeVelocity);
	const V3     shearVelocity    = relativeVelocity - normalVelocity * normal;

	const PairStiffness k = pairStiffness(c, b1.mass, b2.mass);
	shear                 = shear + k.ks * dt * shearVelocity; // the elastic part has a history, the viscous part has none
	const double Fn       = k.kn * pd;
	const double Fv       = k.cn * normalVelocity;
	const double normalF  = Fn + Fv;
	const V3     normalForce = normalF < 0 ? zero3() : normalF * normal; // no viscous attraction
	const double maxFs       = squaredNorm(normalForce) * c.tan2Friction;
	V3           shearVisc   = zero3();
	if (squaredNorm(shear) > maxFs) { // sliding: the elastic force sits on the Coulomb cone, no viscous part
		const double ratio = sqrt(maxFs) / sqrt(squaredNorm(shear));
		shear              = shear * ratio;
	} else
		shearVisc = k.cs * shearVelocity;
	const V3 force = normalForce + shear + shearVisc;

	h.shear         = shear;
	out.force       = force;
	out.torque1     = -cross(c1x, force) + zero3(); // + moment resistance (0)
	out.torque2     = cross(c2x, force) - zero3();
	out.normalF     = normalF < 0 ? 0. : normalF;
	out.penetration = pd;
	return true;
}

// ---- sphere-plane --------------------------------------------------------------------------------------
// A z-plane wall at height z moving with velocity (vx, vy, vz); side = +1 when the spheres are above it
// (a bottom wall), -1 below (a top wall); n = side e_z points from the wall into the sphere. It is the law of
// segforce's SmoothWall engine (with friction as an option), evaluated in the same order:
//     delta = r - side (z_p - z_w) > 0,    m = massRatio m_p,
//     kn = m (pi^2 + ln^2 en) / tc^2,      cn = -2 m ln(en) / tc,
//     F_n = max(0, kn delta + cn v_n),     v_n = n . (v_w - v_c)   (> 0 when approaching),
// v_c = v_p + w_p x (c - x_p) the velocity of the contact point c = x_p - (r - delta/2) n; the sphere gets
// F = F_n n + F_t and the torque (c - x_p) x F, the wall -F. massRatio = 1: a rigid wall of infinite mass, so
// a collision lasts tc with restitution en (YADE's ViscEl against a massless body would be 0.5).
// F_t (only with tan2Friction = mu^2 > 0): elastic ks dt (v_w - v_c)_t summed over the contact's life, capped
// at mu F_n (Coulomb), plus the viscous cs (v_w - v_c)_t while it sticks; ks = 2/7 kn, cs = 2/7 cn (et = en).
struct PlaneWall {
	int    side = 1;
	double z = 0, vx = 0, vy = 0, vz = 0; // [m], [m/s]
	double tc = 0, lnEn = 0;              // collision time [s] > 0 and ln(en) <= 0 of the wall contacts
	double tan2Friction = 0;              // mu_wall^2; 0: frictionless
	double massRatio    = 1;              // m_eff / m_sphere, > 0
	int    mask         = -1;             // touches the spheres with touchesPlanes and groupMask & mask
	// resident mode (advance): a lid moving in z by SmoothWall's law (WallLaws.hpp), no gravity
	int    fixed   = 0; // 1: stays at z whatever vz (a SmoothWall without pressure: vz enters only the contact law)
	double mass    = 0; // [kg]; 0: moves with its prescribed velocity
	double applied = 0; // [N], side P0 A
	double damping = 0; // extra damping c [kg/s] >= 0
};

struct PlaneForces {
	V3 force, torque; // on the sphere
};

SEGFORCE_HD bool planeStep(double dt, const PlaneWall& w, const SphereKin& b, bool wasInContact, V3& shear, PlaneForces& out)
{
	const double pd = b.radius - w.side * (b.pos.z - w.z);
	if (!(pd > 0)) return false;
	const double m                = w.massRatio * b.mass;
	const V3     n                = { 0., 0., double(w.side) };
	const V3     c2x              = -((b.radius - 0.5 * pd) * n);
	const V3     relativeVelocity = V3 { w.vx, w.vy, w.vz } - (b.vel + cross(b.angVel, c2x));
	const double normalVelocity   = dot(n, relativeVelocity);
	const V3     normalForce      = wallNormalForce(m, w.tc, w.lnEn, pd, normalVelocity) * n; // SmoothWall's law (WallLaws.hpp)
	V3           force            = normalForce;
	if (w.tan2Friction > 0) {
		const double pi = 3.14159265358979323846;
		const double kn = m * (pi * pi + w.lnEn * w.lnEn) / (w.tc * w.tc);
		const double cn = -2 * m * w.lnEn / w.tc;
		const V3     shearVelocity = relativeVelocity - normalVelocity * n;
		V3           s             = (wasInContact ? shear : zero3()) + 2.0 / 7.0 * kn * dt * shearVelocity;
		const double maxFs         = squaredNorm(normalForce) * w.tan2Friction;
		V3           visc          = zero3();
		if (squaredNorm(s) > maxFs) s = s * (sqrt(maxFs) / sqrt(squaredNorm(s)));
		else
			visc = 2.0 / 7.0 * cn * shearVelocity;
		shear = s;
		force = force + s + visc;
	} else
		shear = zero3();
	out.force  = force;
	out.torque = cross(c2x, force);
	return true;
}

// ---- pair admission and periodic images ----------------------------------------------------------------
// YADE's Collider::mayCollide for spheres: masks share a bit; members of one clump never interact.
SEGFORCE_HD bool mayInteract(int mask1, int mask2, int clump1, int clump2)
{
	return (mask1 & mask2) != 0 && (clump1 < 0 || clump2 < 0 || clump1 != clump2);
}

// Image shift (YADE's cellDist) of body 2 that brings it next to body 1 along one periodic axis of length L,
// positions being unwrapped; multiplied back by L it is YADE's intrShiftPos for an orthogonal cell.
SEGFORCE_HD double imageShift(double x1, double x2, double L) { return L * rint((x1 - x2) / L); }

}} // namespace segforce::offload
