// rrnn._core.prepare_viability_tables: the strict filter's tables for a set of limits, built (or
// fetched from the process or the disk cache) before a run, so that Python can show a progress
// bar while a slow bound set builds.
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <chrono>
#include <cstdio>
#include <optional>
#include <string>
#include <vector>

#include "rrnn/error.hpp"
#include "rrnn/viability.hpp"

namespace rrnn::py_bind {

namespace py = pybind11;

namespace {

// Thrown through the build when the Python callback raised (or a signal is pending): it unwinds
// the build, which is exception-safe and caches nothing, and the Python error is raised after.
struct Cancelled {};

std::string hex(std::uint64_t key) {
  char s[20];
  std::snprintf(s, sizeof s, "%016llx", static_cast<unsigned long long>(key));
  return s;
}

py::dict prepare(const Limits& limits, int orders, double dt, const py::object& progress) {
  if (orders < 1 || orders > 8)
    throw Error("prepare_viability_tables: orders must be 1..8, got " + std::to_string(orders));
  if (!progress.is_none() && !PyCallable_Check(progress.ptr()))
    throw py::type_error("prepare_viability_tables: progress must be callable or None");
  // One table per distinct bound set; joints with equal bounds share it.
  std::vector<ViabilityBounds> distinct;
  std::vector<std::uint64_t> keys;
  std::vector<int> joint_table;
  for (int j = 0; j < limits.n_joints(); ++j) {
    const ViabilityBounds b = ViabilityBounds::from_limits(limits, j, dt, orders);
    const std::uint64_t key = ViabilityTable::key_for(b);
    int found = -1;
    for (std::size_t i = 0; i < keys.size(); ++i)
      if (keys[i] == key) found = static_cast<int>(i);
    if (found < 0) {
      found = static_cast<int>(keys.size());
      distinct.push_back(b);
      keys.push_back(key);
    }
    joint_table.push_back(found);
  }
  std::vector<std::shared_ptr<const ViabilityTable>> tables(distinct.size());
  std::vector<TableSource> sources(distinct.size(), TableSource::Built);
  std::optional<py::error_already_set> error;
  const bool report = !progress.is_none();
  const auto start = std::chrono::steady_clock::now();
  {
    // The build runs without the GIL; the callback takes it only to check for signals (Ctrl-C)
    // and to call progress.
    py::gil_scoped_release release;
    const double count = static_cast<double>(distinct.size());
    for (std::size_t i = 0; i < distinct.size() && !error; ++i) {
      auto callback = [&, i](double fraction) {
        py::gil_scoped_acquire acquire;
        if (PyErr_CheckSignals() != 0) {
          error.emplace();
          throw Cancelled{};
        }
        if (!report) return;
        try {
          progress((static_cast<double>(i) + fraction) / count);
        } catch (py::error_already_set& e) {
          error.emplace(std::move(e));
          throw Cancelled{};
        }
      };
      try {
        tables[i] = viability_table(distinct[i], {}, callback, &sources[i]);
      } catch (const Cancelled&) {
        break;
      }
    }
  }
  if (error) throw std::move(*error);
  // The cache's first failure in this process, as one warning: the run goes on without it.
  const std::string cache_warning = viability_cache_take_warning();
  if (!cache_warning.empty() &&
      PyErr_WarnEx(PyExc_RuntimeWarning, ("rrnn: " + cache_warning).c_str(), 1) != 0) {
    throw py::error_already_set();
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  double build_seconds = 0;
  long rows = 0;
  std::size_t bytes = 0;
  long hits[3] = {0, 0, 0};
  py::list key_list;
  for (std::size_t i = 0; i < tables.size(); ++i) {
    if (sources[i] == TableSource::Built) build_seconds += tables[i]->build_seconds();
    rows += tables[i]->rows();
    bytes += tables[i]->bytes();
    ++hits[static_cast<int>(sources[i])];
    key_list.append(hex(keys[i]));
  }
  py::dict out;
  out["tables"] = static_cast<long>(tables.size());
  out["joint_table"] = joint_table;
  out["keys"] = key_list;
  out["seconds"] = seconds;
  out["build_seconds"] = build_seconds;
  out["bytes"] = static_cast<long long>(bytes);
  out["rows"] = rows;
  py::dict h;
  h["memory"] = hits[static_cast<int>(TableSource::Memory)];
  h["disk"] = hits[static_cast<int>(TableSource::Disk)];
  h["built"] = hits[static_cast<int>(TableSource::Built)];
  out["hits"] = h;
  const std::string dir = viability_cache_dir();
  out["cache_dir"] = dir.empty() ? py::object(py::none()) : py::object(py::str(dir));
  out["cache_warning"] =
      cache_warning.empty() ? py::object(py::none()) : py::object(py::str(cache_warning));
  return out;
}

}  // namespace

void bind_viability(py::module_& m) {
  m.def("prepare_viability_tables", &prepare, py::arg("limits"), py::arg("orders"), py::arg("dt"),
        py::arg("progress") = py::none(),
        "Builds, or fetches from this process or the disk cache ($RRNN_CACHE_DIR, else\n"
        "$XDG_CACHE_HOME/rrnn or ~/.cache/rrnn; RRNN_CACHE_DIR='' disables it), the strict\n"
        "filter's table of every distinct per-joint bound set of `limits` for orders 1..`orders`\n"
        "at step `dt` (s). progress(fraction in [0, 1]) is called while tables are built, with\n"
        "the GIL held; an exception it raises (or Ctrl-C) stops the build and is raised here.\n"
        "The tables stay alive in the process (most recently used, up to 64 MiB), so a strict\n"
        "controller made next with the same limits finds them. Returns a dict: tables,\n"
        "joint_table (table index per joint), keys (hex), seconds (wall), build_seconds (of the\n"
        "tables built now), bytes, rows, hits {memory, disk, built}, cache_dir (None: off),\n"
        "cache_warning (the cache directory's first problem in this process, else None; it is\n"
        "also issued once as a RuntimeWarning, and the run goes on without the disk cache).");
}

}  // namespace rrnn::py_bind
