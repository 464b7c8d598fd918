// EngineBase: what every segforce engine shares to behave like one of YADE's own GlobalEngines:
// a class name YADE's ClassFactory knows, Python attributes (keyword constructor, dict(), updateAttrs,
// pickling) and validation when the attributes are set through the constructor.
//
// Attributes are written once per engine, in a table (the way YADE's own classes declare theirs; the macro's
// continuation backslashes are left out of this comment):
//     #define MY_ENGINE_ATTRIBUTES(A)
//         A(double, k, 100, "N/m", "Spring constant, >= 0.")
//         A(int, mask, -1, "", "Spheres take part if groupMask & mask.")
//     class MyEngine : public EngineBase<MyEngine> { public: SEGFORCE_ATTRIBUTES(MyEngine, MY_ENGINE_ATTRIBUTES) ... };
// One row is (type, name, default, unit, doc); SEGFORCE_ATTRIBUTES makes from the table the members with their
// defaults, serializeAttributes(ar) (each attribute under its name; doubles as exact text, so NaN survives XML)
// and registerAttributes(c) (a Python property each, its doc ending with the unit). pySetAttr and pyDict go
// through those same properties.
#pragma once

#include "Serialization.hpp"
#include "abi/SelfCheck.hpp"
#include "abi/YadeAbi.hpp"

#include <boost/python/raw_function.hpp>

#include <omp.h>

#include <algorithm>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

namespace segforce {

namespace py = boost::python;
using abi::Real;
using abi::Vector3r;

constexpr double g0 = 9.81;                                   // m/s^2, reference gravity for F-hat
constexpr double NaN = std::numeric_limits<double>::quiet_NaN(); // "not set" for optional attributes
constexpr double Inf = std::numeric_limits<double>::infinity();

// Raised for bad attribute values; Boost.Python turns std::invalid_argument into Python's ValueError.
struct BadAttribute : std::invalid_argument {
	BadAttribute(const std::string& cls, const std::string& msg)
	        : std::invalid_argument(cls + ": " + msg)
	{
	}
};

// Re-collect an engine's participating spheres when bodies were added or removed since the last call.
inline void refreshSpheres(const yade::Scene* scene, int mask, std::vector<abi::SphereBody>& spheres, std::size_t& slots)
{
	if (abi::bodySlots(scene) == slots) return;
	abi::collectSpheres(scene, mask, spheres);
	slots = abi::bodySlots(scene);
}

template <class Derived> class PyEngineClass;

template <class Derived> class EngineBase : public yade::GlobalEngine {
public:
	std::string getClassName() const override { return Derived::pyName; }
	std::string getBaseClassName(unsigned int i = 0) const override { return i == 0 ? "GlobalEngine" : ""; }
	int         getBaseClassNumber() const override { return 1; }

	// YADE calls these for updateAttrs() and unpickling; route them through the Python properties.
	void pySetAttr(const std::string& key, const py::object& value) override
	{
		if (!isOwnAttribute(key)) return GlobalEngine::pySetAttr(key, value);
		py::setattr(self(), key.c_str(), value);
	}
	py::dict pyDict() const override
	{
		py::dict   d = GlobalEngine::pyDict();
		py::object s = const_cast<EngineBase*>(this)->self();
		for (const auto& name : attributeNames())
			d[name] = s.attr(name.c_str());
		return d;
	}
	// Called by YADE after the keyword constructor and after loading a saved scene.
	void callPostLoad() override
	{
		static_cast<Derived*>(this)->validate(false);
		GlobalEngine::callPostLoad();
	}

	static std::vector<std::string>& attributeNames()
	{
		static std::vector<std::string> names;
		return names;
	}

	// Throws BadAttribute naming this class.
	[[noreturn]] static void reject(const std::string& msg) { throw BadAttribute(Derived::pyName, msg); }

	// OffloadEngine's resident mode carries some engines: it marks them at each iteration, and they then do nothing
	// of their own in that iteration (not saved: a loaded scene starts unmarked).
	void markEmulated() { emulatedAt_ = abi::iter(scene); }
	bool emulatedNow() const { return emulatedAt_ == abi::iter(scene); }

	// Threads for this engine's parallel loops: Engine::ompThreads if set, never more than YADE's
	// ForceContainer has per-thread buffers for (omp_get_max_threads() at its construction).
	int threads() const { return std::max(1, std::min(ompThreads > 0 ? ompThreads : omp_get_max_threads(), omp_get_max_threads())); }

	template <class Archive> void serializeBase(Archive& ar)
	{
		// base_object of Derived (not of this intermediate class): Boost registers the Derived -> GlobalEngine
		// cast it needs to save a shared_ptr<Engine> that points to a Derived.
		ar& boost::serialization::make_nvp("GlobalEngine", boost::serialization::base_object<yade::GlobalEngine>(static_cast<Derived&>(*this)));
	}

private:
	long emulatedAt_ = -1;
	static bool isOwnAttribute(const std::string& key)
	{
		for (const auto& n : attributeNames())
			if (n == key) return true;
		return false;
	}
	py::object self() { return py::object(boost::static_pointer_cast<Derived>(shared_from_this())); }
};

// Registers Derived as a Python class deriving from YADE's GlobalEngine in the given scope (yade.wrapper).
template <class Derived> class PyEngineClass {
public:
	using Class = py::class_<Derived, boost::shared_ptr<Derived>, py::bases<yade::GlobalEngine>, boost::noncopyable>;

	PyEngineClass(const char* doc)
	        : cls_(Derived::pyName, doc, py::no_init)
	{
		EngineBase<Derived>::attributeNames().clear();
		cls_.def("__init__", py::raw_function(&construct, 1));
	}

	// A read-write attribute held by value (double, int, bool, std::string).
	template <class M> PyEngineClass& attr(const char* name, M Derived::*member, const char* doc)
	{
		cls_.add_property(
		        name,
		        py::make_getter(member, py::return_value_policy<py::return_by_value>()),
		        py::make_setter(member, py::return_value_policy<py::return_by_value>()),
		        doc);
		EngineBase<Derived>::attributeNames().push_back(name);
		return *this;
	}
	// A read-write list (std::vector of double, int, ...), a Python list on the Python side.
	template <class T> PyEngineClass& attr(const char* name, std::vector<T> Derived::*member, const char* doc)
	{
		auto get = [member](const Derived& e) {
			py::list l;
			for (const T& v : e.*member)
				l.append(v);
			return l;
		};
		auto set = [member](Derived& e, const py::object& seq) {
			std::vector<T> v;
			for (py::ssize_t i = 0, n = py::len(seq); i < n; ++i)
				v.push_back(py::extract<T>(seq[i]));
			e.*member = v;
		};
		cls_.add_property(
		        name,
		        py::make_function(get, py::default_call_policies(), boost::mpl::vector<py::list, const Derived&>()),
		        py::make_function(set, py::default_call_policies(), boost::mpl::vector<void, Derived&, const py::object&>()),
		        doc);
		EngineBase<Derived>::attributeNames().push_back(name);
		return *this;
	}
	// A read-only property computed by fn(const Derived&) -> R (state the engine exposes, such as a count).
	template <class R, class F> PyEngineClass& readonly(const char* name, F fn, const char* doc)
	{
		cls_.add_property(name, py::make_function(fn, py::default_call_policies(), boost::mpl::vector<R, const Derived&>()), doc);
		return *this;
	}
	Class& cls() { return cls_; }

private:
	Class cls_;

	static boost::shared_ptr<Derived> makeDefault() { return boost::shared_ptr<Derived>(new Derived); }

	// Derived(**kw): only keyword arguments, each an existing attribute; validated once all are set.
	static py::object construct(py::tuple args, py::dict kw)
	{
		py::object self = args[0];
		if (py::len(args) > 1) {
			PyErr_SetString(PyExc_TypeError, (std::string(Derived::pyName) + " takes keyword arguments only").c_str());
			py::throw_error_already_set();
		}
		static py::object* ctor = new py::object(py::make_constructor(&makeDefault)); // leaked: outlives Python
		(*ctor)(self);
		py::object cls   = self.attr("__class__");
		py::list   items = kw.items();
		for (py::ssize_t i = 0, n = py::len(items); i < n; ++i) {
			std::string key = py::extract<std::string>(items[i][0]);
			if (!PyObject_HasAttrString(cls.ptr(), key.c_str())) {
				PyErr_SetString(PyExc_AttributeError, (std::string(Derived::pyName) + " has no attribute '" + key + "'").c_str());
				py::throw_error_already_set();
			}
			py::setattr(self, key.c_str(), items[i][1]);
		}
		Derived& engine = py::extract<Derived&>(self);
		engine.callPostLoad();
		return py::object();
	}
};

template <class Archive> void serializeAttribute(Archive& ar, const char* name, double& x) { serializeReal(ar, name, x); }
template <class Archive, class T> void serializeAttribute(Archive& ar, const char* name, T& x) { ar& boost::serialization::make_nvp(name, x); }
inline std::string attributeDoc(const char* doc, const char* unit) { return *unit ? std::string(doc) + " [" + unit + "]" : std::string(doc); }

} // namespace segforce

#define SEGFORCE_ATTR_DECLARE(type, name, def, unit, doc) type name = def;
#define SEGFORCE_ATTR_SERIALIZE(type, name, def, unit, doc) ::segforce::serializeAttribute(ar, #name, name);
#define SEGFORCE_ATTR_REGISTER(type, name, def, unit, doc) c.attr(#name, &Self::name, ::segforce::attributeDoc(doc, unit).c_str());
#define SEGFORCE_ATTRIBUTES(Class, TABLE)                                                                                    \
	TABLE(SEGFORCE_ATTR_DECLARE)                                                                                         \
	template <class Archive> void serializeAttributes(Archive& ar) { TABLE(SEGFORCE_ATTR_SERIALIZE) }                   \
	static void registerAttributes(::segforce::PyEngineClass<Class>& c)                                                  \
	{                                                                                                                    \
		using Self = Class;                                                                                          \
		TABLE(SEGFORCE_ATTR_REGISTER)                                                                                \
	}
