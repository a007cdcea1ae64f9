// The viability table cache: one table per key in a process (weak pointers, plus the most
// recently used ones kept alive), then a directory of table files, then a build. A cache file is
// only an optimisation, so every problem with it (missing, damaged, foreign, unwritable) falls
// back to building; a wrong table is never used because load() checks the key, the format and a
// checksum, and made_from() checks the bounds and options bit for bit.
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <deque>
#include <filesystem>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include "rrnn/error.hpp"
#include "rrnn/viability.hpp"

namespace rrnn {

namespace {

namespace fs = std::filesystem;

// Recently used tables stay alive up to this many bytes, so that building a controller, dropping
// it and building the next one with the same bounds (a Python session, a parameter sweep) does
// not rebuild or reload; 64 MiB holds two N = 8 tables at 1 ms.
constexpr std::size_t kRecentBytes = std::size_t(64) << 20;

struct Memory {
  std::mutex mutex;
  std::map<std::uint64_t, std::weak_ptr<const ViabilityTable>> alive;
  std::deque<std::shared_ptr<const ViabilityTable>> recent;  // most recent last
};

// Never destroyed: a controller destroyed during static destruction may still look tables up.
Memory& memory() {
  static Memory* m = new Memory;
  return *m;
}

// Under the lock: marks t as the most recently used one, evicting the oldest beyond the budget.
void touch(Memory& m, const std::shared_ptr<const ViabilityTable>& t) {
  for (auto it = m.recent.begin(); it != m.recent.end(); ++it)
    if (*it == t) {
      m.recent.erase(it);
      break;
    }
  m.recent.push_back(t);
  std::size_t total = 0;
  for (const auto& r : m.recent) total += r->bytes();
  while (m.recent.size() > 1 && total > kRecentBytes) {
    total -= m.recent.front()->bytes();
    m.recent.pop_front();
  }
}

std::shared_ptr<const ViabilityTable> find_alive(std::uint64_t key, const ViabilityBounds& b,
                                                 const ViabilityOptions& o) {
  Memory& m = memory();
  std::lock_guard<std::mutex> lock(m.mutex);
  const auto it = m.alive.find(key);
  if (it == m.alive.end()) return nullptr;
  auto t = it->second.lock();
  if (!t || !t->made_from(b, o)) return nullptr;
  touch(m, t);
  return t;
}

// Registers t; when another thread registered an equal table meanwhile, returns that one, so
// that every joint of the process shares one copy.
std::shared_ptr<const ViabilityTable> remember(std::shared_ptr<const ViabilityTable> t) {
  Memory& m = memory();
  std::lock_guard<std::mutex> lock(m.mutex);
  for (auto it = m.alive.begin(); it != m.alive.end();)
    it = it->second.expired() ? m.alive.erase(it) : std::next(it);
  auto& slot = m.alive[t->key()];
  if (auto other = slot.lock(); other && other->made_from(t->bounds(), t->options())) {
    t = other;
  } else {
    slot = t;
  }
  touch(m, t);
  return t;
}

// The first problem met with the cache directory in this process (a folder that cannot be
// read, created or written), kept for one warning: the run goes on without the disk cache, and
// every table it needs is built, which can take seconds.
struct Problem {
  std::mutex mutex;
  std::string first;
  bool taken = false;
};

Problem& problem() {
  static Problem* p = new Problem;
  return *p;
}

void note_problem(const std::string& dir, const std::string& reason) {
  Problem& p = problem();
  std::lock_guard<std::mutex> lock(p.mutex);
  if (!p.first.empty()) return;
  p.first = "viability cache '" + dir + "' is not usable (" + reason +
            "): tables are built and not kept on disk; set RRNN_CACHE_DIR to a writable "
            "folder, or to '' to turn the disk cache off";
}

std::shared_ptr<const ViabilityTable> load_from_disk(const std::string& dir,
                                                     const std::string& path, std::uint64_t key,
                                                     const ViabilityBounds& b,
                                                     const ViabilityOptions& o) {
  std::error_code ec;
  const fs::file_status status = fs::status(path, ec);
  if (ec && ec != std::errc::no_such_file_or_directory) {
    note_problem(dir, ec.message());
    return nullptr;
  }
  if (!fs::is_regular_file(status)) return nullptr;
  try {
    auto t = ViabilityTable::load(path, key);
    if (!t->made_from(b, o)) return nullptr;
    // The modification time is the pruning's "last used": a hit counts as a use.
    fs::last_write_time(path, fs::file_time_type::clock::now(), ec);
    return t;
  } catch (const std::exception&) {
    return nullptr;  // damaged, truncated, foreign or unreadable: rebuilt and overwritten
  }
}

bool starts_with(const std::string& s, const char* prefix) { return s.rfind(prefix, 0) == 0; }

// Keeps the directory's table files within viability_cache_max_bytes(): a certification run
// meets thousands of bound sets (1 280 at 10^6 cases, 1.7 GB), and a table at h = 10 us is
// 0.6 GB, so an unbounded cache fills a disk. Best effort, like the rest of the disk cache:
// files another process removes or replaces meanwhile are skipped.
void prune_disk(const std::string& dir, const std::string& keep_name) {
  const std::uintmax_t budget = viability_cache_max_bytes();
  struct Entry {
    fs::file_time_type time;
    std::uintmax_t size;
    fs::path path;
  };
  std::vector<Entry> tables;
  std::uintmax_t total = 0;
  const auto now = fs::file_time_type::clock::now();
  std::error_code ec;
  fs::directory_iterator it(dir, ec), end;
  for (; !ec && it != end; it.increment(ec)) {
    std::error_code e;
    if (!it->is_regular_file(e)) continue;
    const std::string name = it->path().filename().string();
    if (!starts_with(name, "viability-")) continue;
    const auto time = it->last_write_time(e);
    if (e) continue;
    if (name.find(".bin.tmp-") != std::string::npos) {
      if (now - time > std::chrono::hours(1)) fs::remove(it->path(), e);
      continue;
    }
    if (name.size() < 4 || name.compare(name.size() - 4, 4, ".bin") != 0) continue;
    const std::uintmax_t size = it->file_size(e);
    if (e) continue;
    total += size;
    if (name != keep_name) tables.push_back({time, size, it->path()});
  }
  if (total <= budget) return;
  std::sort(tables.begin(), tables.end(),
            [](const Entry& a, const Entry& b) { return a.time < b.time; });
  for (const Entry& t : tables) {
    if (total <= budget) break;
    std::error_code e;
    if (fs::remove(t.path, e)) total -= t.size;
  }
}

// Temporary file in the same directory, then a rename, so that a reader never sees half a file
// and concurrent writers (threads or processes) each publish a complete one.
void store_on_disk(const ViabilityTable& t, const std::string& dir, const std::string& path) {
  static std::atomic<unsigned> serial{0};
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) {
    std::error_code e;
    if (!fs::is_directory(dir, e)) {
      note_problem(dir, ec.message());
      return;
    }
  }
  char suffix[64];
  std::snprintf(suffix, sizeof suffix, ".tmp-%ld-%u", static_cast<long>(getpid()),
                serial.fetch_add(1));
  const std::string temp = path + suffix;
  try {
    t.save(temp);
    fs::rename(temp, path, ec);
    if (!ec) {
      prune_disk(dir, fs::path(path).filename().string());
      return;
    }
    note_problem(dir, ec.message());
  } catch (const std::exception& e) {
    // Read-only directory, full disk, ...: the table is still used, only not cached.
    note_problem(dir, e.what());
  }
  fs::remove(temp, ec);
}

}  // namespace

const char* to_string(TableSource source) {
  switch (source) {
    case TableSource::Memory:
      return "memory";
    case TableSource::Disk:
      return "disk";
    case TableSource::Built:
      return "built";
  }
  return "?";
}

std::string viability_cache_dir() {
  if (const char* d = std::getenv("RRNN_CACHE_DIR")) return d;  // set but empty: disabled
  // XDG: a relative XDG_CACHE_HOME is invalid and ignored.
  if (const char* x = std::getenv("XDG_CACHE_HOME"); x && x[0] == '/')
    return std::string(x) + "/rrnn";
  if (const char* h = std::getenv("HOME"); h && *h) return std::string(h) + "/.cache/rrnn";
  return "";
}

std::string viability_cache_file(std::uint64_t key) {
  const std::string dir = viability_cache_dir();
  if (dir.empty()) return "";
  char name[64];
  std::snprintf(name, sizeof name, "viability-%016llx.bin", static_cast<unsigned long long>(key));
  return (fs::path(dir) / name).string();
}

std::uintmax_t viability_cache_max_bytes() {
  constexpr double kDefaultMiB = 2048;
  double mib = kDefaultMiB;
  if (const char* v = std::getenv("RRNN_CACHE_MAX_MB"); v && *v) {
    char* stop = nullptr;
    const double x = std::strtod(v, &stop);
    // Not a number, or trailing text: the default (the cache is an optimisation, never an error).
    if (stop != v && *stop == '\0' && std::isfinite(x) && x >= 0) mib = x;
  }
  return static_cast<std::uintmax_t>(std::min(mib * 1048576.0, 9.0e18));
}

std::string viability_cache_take_warning() {
  Problem& p = problem();
  std::lock_guard<std::mutex> lock(p.mutex);
  if (p.taken || p.first.empty()) return "";
  p.taken = true;
  return p.first;
}

void viability_forget_tables() {
  Memory& m = memory();
  std::deque<std::shared_ptr<const ViabilityTable>> drop;
  {
    std::lock_guard<std::mutex> lock(m.mutex);
    m.alive.clear();
    drop.swap(m.recent);
  }
  // The tables are freed here, outside the lock.
}

std::shared_ptr<const ViabilityTable> viability_table(const ViabilityBounds& bounds,
                                                      const ViabilityOptions& options,
                                                      const std::function<void(double)>& progress,
                                                      TableSource* source) {
  bounds.validate();
  const std::uint64_t key = ViabilityTable::key_for(bounds, options);
  if (auto t = find_alive(key, bounds, options)) {
    if (source) *source = TableSource::Memory;
    return t;
  }
  const std::string dir = viability_cache_dir();
  const std::string path = dir.empty() ? "" : viability_cache_file(key);
  if (!path.empty()) {
    std::shared_ptr<const ViabilityTable> t;
    try {
      t = load_from_disk(dir, path, key, bounds, options);
    } catch (const std::exception& e) {  // e.g. std::bad_alloc of a huge damaged header
      note_problem(dir, e.what());
    }
    if (t) {
      if (source) *source = TableSource::Disk;
      return remember(std::move(t));
    }
  }
  auto t = ViabilityTable::build(bounds, options, progress);
  // A table without sets is a clamp, built in microseconds: not worth a file.
  if (!path.empty() && t->has_sets()) {
    try {
      store_on_disk(*t, dir, path);
    } catch (const std::exception& e) {  // the cache is an optimisation, never an error
      note_problem(dir, e.what());
    }
  }
  if (source) *source = TableSource::Built;
  return remember(std::move(t));
}

}  // namespace rrnn
