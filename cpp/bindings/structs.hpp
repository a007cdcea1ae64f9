#pragma once
// Binding of plain parameter structs (ruckig's python.cpp pattern): the C++ struct is the Python
// object, so every default lives once, in C++. Fields are read/write properties whose setters
// check the type (a bool is not an int, an int is not a bool) and raise rrnn.RrnnError naming the
// field; the keyword constructor takes any subset of the fields; __repr__ pastes back as Python.
#include <pybind11/eigen.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <string>
#include <type_traits>
#include <vector>

#include "common.hpp"
#include "rrnn/error.hpp"
#include "rrnn/limits.hpp"

namespace rrnn::py_bind {

/// A Python literal for `value`: floats round-trip (repr), non-finite ones as float('inf'),
/// arrays and lists recursively; other objects by their repr.
std::string py_literal(const py::handle& value);

template <class F>
F convert_field(const py::handle& v, const std::string& owner, const char* name) {
  auto fail = [&](const char* expected) {
    throw Error(owner + "." + name + " must be " + expected + ", got " + std::string(py::repr(v)) +
                    " (" + std::string(py::str(v.get_type().attr("__name__"))) + ")",
                name);
  };
  if constexpr (std::is_same_v<F, bool>) {
    if (!py::isinstance<py::bool_>(v)) fail("True or False");
    return v.cast<bool>();
  } else if constexpr (std::is_integral_v<F>) {
    // numpy integers have __index__ too; a bool has it as well, but True is not an order count.
    const bool is_bool =
        py::isinstance<py::bool_>(v) ||
        py::hasattr(v, "dtype") && py::str(v.attr("dtype")).cast<std::string>() == "bool";
    if (is_bool || !py::hasattr(v, "__index__")) fail("an integer");
    return v.attr("__index__")().cast<F>();
  } else if constexpr (std::is_floating_point_v<F>) {
    if (py::isinstance<py::bool_>(v) || py::isinstance<py::str>(v) ||
        !py::hasattr(v, "__float__")) {
      fail("a number");
    }
    return v.attr("__float__")().cast<F>();
  } else {
    try {
      return v.cast<F>();
    } catch (const py::cast_error&) {
      fail("of the documented type and shape");
    }
    return F{};
  }
}

template <class T>
class StructBinder {
 public:
  StructBinder(py::module_& m, const char* python_name, const char* doc)
      : cls_(m, python_name, doc), name_(python_name) {}

  template <class F>
  StructBinder& field(const char* name, F T::*member, const char* doc) {
    fields_.push_back(name);
    const std::string owner = name_;
    cls_.def_property(
        name, [member](const T& t) { return t.*member; },
        [member, owner, name](T& t, const py::handle& v) {
          t.*member = convert_field<F>(v, owner, name);
        },
        doc);
    return *this;
  }

  /// Adds __init__(**fields), __repr__, __eq__ (by value of every field) and `fields`.
  py::class_<T>& finish() {
    const std::vector<std::string> fields = fields_;
    const std::string owner = name_;
    cls_.def(py::init([fields, owner](const py::kwargs& kw) {
      T t{};
      py::object self = py::cast(&t, py::return_value_policy::reference);
      for (const auto& item : kw) {
        const std::string key = py::str(item.first);
        if (std::find(fields.begin(), fields.end(), key) == fields.end()) {
          std::string list;
          for (const auto& f : fields) list += (list.empty() ? "" : ", ") + f;
          throw Error(owner + " has no field '" + key + "'; its fields are " + list);
        }
        self.attr(key.c_str()) = item.second;
      }
      return t;
    }));
    cls_.def("__repr__", [fields, owner](const py::object& self) {
      // Only fields that differ from the default: short, and still exact when pasted back.
      const py::object defaults = self.get_type()();
      std::string out = "rrnn." + owner + "(";
      bool first = true;
      for (const auto& f : fields) {
        const std::string value = py_literal(self.attr(f.c_str()));
        if (value == py_literal(defaults.attr(f.c_str()))) continue;
        out += (first ? "" : ", ") + f + "=" + value;
        first = false;
      }
      return out + ")";
    });
    cls_.def("__eq__", [fields](const py::object& a, const py::object& b) {
      if (!a.get_type().is(b.get_type())) return false;
      for (const auto& f : fields) {
        if (py_literal(a.attr(f.c_str())) != py_literal(b.attr(f.c_str()))) return false;
      }
      return true;
    });
    cls_.def(
        "replace",
        [fields](const py::object& self, const py::kwargs& kw) {
          py::dict all;
          for (const auto& f : fields) all[f.c_str()] = self.attr(f.c_str());
          for (const auto& item : kw) all[item.first] = item.second;
          return self.get_type()(**all);
        },
        "A copy with the given fields changed.");
    cls_.attr("fields") = py::tuple(py::cast(fields));
    return cls_;
  }

  py::class_<T>& cls() { return cls_; }

 private:
  py::class_<T> cls_;
  std::string name_;
  std::vector<std::string> fields_;
};

/// pybind11 answers arguments of the wrong type with a TypeError of its own ("incompatible
/// function arguments"); this re-binds `scope.name` so that such a call raises the package's one
/// error instead, saying what was expected. The original overloads, docstring and signature
/// lines are kept. kind: a method or __init__ (self first), a static method, or a function.
enum class Callable { Method, Static, Function };

template <class Scope>
void guard_arguments(Scope& scope, const char* name, const std::string& expected, Callable kind) {
  const py::object original = scope.attr(name);
  const std::string label = name;
  auto translate = [label, expected](py::error_already_set& e, const py::args& args) {
    if (e.matches(PyExc_TypeError) &&
        std::string(e.what()).find("incompatible") != std::string::npos) {
      // One line: numpy's repr of a 2-D array spans several.
      std::string got;
      for (char c : std::string(py::repr(args))) {
        const bool space = std::isspace(static_cast<unsigned char>(c));
        if (!(space && !got.empty() && got.back() == ' ')) got += space ? ' ' : c;
      }
      throw Error(label + ": expected " + expected + ", got " + got);
    }
    throw;
  };
  const py::object doc = original.attr("__doc__");
  // The wrapper's own "(*args, **kwargs)" signature would hide the original's.
  py::options options;
  options.disable_function_signatures();
  if (kind == Callable::Method) {
    scope.attr(name) = py::cpp_function(
        [original, translate](py::object self, py::args args, py::kwargs kw) -> py::object {
          try {
            return original(self, *args, **kw);
          } catch (py::error_already_set& e) {
            translate(e, args);
            throw;
          }
        },
        py::name(name), py::is_method(scope),
        py::doc(doc.is_none() ? "" : py::str(doc).cast<std::string>().c_str()));
  } else {
    py::cpp_function f(
        [original, translate](py::args args, py::kwargs kw) -> py::object {
          try {
            return original(*args, **kw);
          } catch (py::error_already_set& e) {
            translate(e, args);
            throw;
          }
        },
        py::name(name), py::scope(scope),
        py::doc(doc.is_none() ? "" : py::str(doc).cast<std::string>().c_str()));
    scope.attr(name) = kind == Callable::Static ? py::object(py::staticmethod(f)) : py::object(f);
  }
}

/// Limits as (orders + 1, n) arrays, or from them.
Limits limits_from(const Eigen::MatrixXd& lower, const Eigen::MatrixXd& upper);

}  // namespace rrnn::py_bind
