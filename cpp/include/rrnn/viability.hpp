#pragma once
// The strict viability filter: per joint, the admissible θ^(N) closest to a nominal one such that
// the chain of orders 0..N stays inside its bounds at every sample, for ever (recursively
// feasible). See docs/viability.md for the construction, the guarantees and the measurements.
#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "rrnn/limits.hpp"

namespace rrnn {

namespace detail {
/// Memory for a table's search array: blocks of 2 MiB or more are placed on 2 MiB boundaries and
/// offered to Linux's transparent huge pages (madvise), so a search that starts from cold caches
/// misses the TLB once per 2 MiB instead of once per 4 KiB page. Elsewhere, or when the kernel
/// declines, it is plain aligned memory.
void* huge_page_allocate(std::size_t bytes);
void huge_page_free(void* p, std::size_t bytes) noexcept;
template <class T>
struct HugePageAllocator {
  using value_type = T;
  HugePageAllocator() = default;
  template <class U>
  HugePageAllocator(const HugePageAllocator<U>&) noexcept {}
  T* allocate(std::size_t n) { return static_cast<T*>(huge_page_allocate(n * sizeof(T))); }
  void deallocate(T* p, std::size_t n) noexcept { huge_page_free(p, n * sizeof(T)); }
  template <class U>
  bool operator==(const HugePageAllocator<U>&) const noexcept {
    return true;
  }
  template <class U>
  bool operator!=(const HugePageAllocator<U>&) const noexcept {
    return false;
  }
};
/// Doubles per node record and per row record of Set::walk for N orders.
constexpr int walk_node_size(int n) { return 5 + 3 * n; }
constexpr int walk_row_size(int n) { return n + 2; }
}  // namespace detail

/// The bounds of one joint's chain x = (θ, θ̇, …, θ^(N−1)) driven by u = θ^(N) held over dt.
///
/// Only symmetric bounds are supported for orders >= 1: from_limits() takes the conservative
/// symmetric box min(−lower_k, upper_k). The angle box may be asymmetric and either side may be
/// infinite.
struct ViabilityBounds {
  static constexpr double kInf = std::numeric_limits<double>::infinity();
  int orders = 1;              ///< N, 1..8: u = θ^(N) is the filtered input
  double dt = 1e-3;            ///< s, the zero-order-hold step h
  double angle_lower = -kInf;  ///< rad
  double angle_upper = kInf;   ///< rad
  /// b_1..b_N (rad/s^k), size N, each > 0; b_k = +inf (k < N) means order k is unbounded.
  /// b_N must be finite.
  Eigen::VectorXd rate;

  /// Joint `joint` (0-based) of `limits`, orders 1..N: |x_k| <= min(−lower, upper), with
  /// N = `orders`, or limits.orders() when `orders` < 0 (N > limits.orders() is refused).
  static ViabilityBounds from_limits(const Limits& limits, int joint, double dt, int orders = -1);
  /// Throws rrnn::Error naming the quantity, order, value and bound when the bounds are unusable.
  void validate() const;
  /// Paste-able reproduction, every double in its shortest exact form.
  std::string to_string() const;
};

/// Construction parameters; they enter the table's key.
struct ViabilityOptions {
  /// Every row is tightened to (1 − tightening) of its bound, so that round-off in x⁺ = Φx + Γu
  /// cannot carry a sample past the true bound.
  double tightening = 1e-6;
  /// Margin of the single "final resting angle" row (x_0 + G_∞ z), as a fraction of the angle
  /// scale (half the angle range when both sides are finite). Position rows whose distance to the
  /// G_∞ row is below the margin are dropped; a smaller margin means more rows, a larger one a
  /// smaller set (1e-3 of ±2 rad: the joints stop at least 2 mrad short of the angle bound).
  double position_margin = 1e-3;
  /// Brake family: R = factor · ρ* for each factor, ρ* maximising the smallest bound fraction
  /// the brake can reach along each order's axis.
  std::vector<double> rho_factors = {1.0, 1e-2, 1e-4};
  /// Rows per leaf of the search tree.
  int block_rows = 8;
  /// Also hold every order within its bound between the samples, not only at them: order k
  /// (k <= N − 2) is tightened by h²/8 times the bound of order k + 2 (orders N − 1 and N are
  /// exact between samples). False: sets exact at the samples only, whose inter-sample excess
  /// is at most that amount (docs/viability.md §2, item 3).
  bool between_samples = true;
  /// Longest allowed horizon (steps) of one output-admissible set; beyond it build() throws.
  long max_horizon = 4000000;
};

/// One joint's tables: for each brake u = −K_i z (z = (x_1..x_{N−1})), the maximal
/// output-admissible set S_i (Gilbert–Tan) made finite, as rows lo <= w·ŷ <= hi on the scaled
/// state ŷ, arranged in a tree of row blocks. Immutable once built; share one table between the
/// joints with equal bounds (std::shared_ptr<const ViabilityTable>).
class ViabilityTable {
 public:
  /// Tree node. Leaf: rows [a, a + b). Inner: children a and b (b = −1: none). Nodes are in
  /// depth-first preorder, so a search walks memory mostly forwards.
  struct Node {
    std::int32_t a, b;
    std::int32_t leaf;
  };
  struct Set {
    Eigen::VectorXd gain;             ///< K (physical), u = −Σ_k gain(k−1)·x_k, k = 1..N−1
    double rho = 0;                   ///< R of the LQR in bound-scaled coordinates
    long horizon = 0;                 ///< steps n of the rows kept (box/input rows)
    long position_horizon = 0;        ///< steps n of the position rows before the G_∞ row
    std::vector<double> w;            ///< rows × N coefficients on ŷ
    std::vector<double> lo, hi;       ///< rows bounds on w·ŷ
    std::vector<std::int32_t> step;   ///< n of the row (−1: the G_∞ row)
    std::vector<std::uint8_t> order;  ///< 0: angle, k: order k, N: input of the brake
    std::vector<Node> nodes;          ///< nodes[0] is the root
    /// Per node, the node that follows its subtree in preorder (nodes.size() after the last), so
    /// a search runs without a stack: a node that holds, or a leaf, continues at next[id], an
    /// inner node that does not hold at id + 1 (its first child). Derived from nodes (build and
    /// load), not stored in the file.
    std::vector<std::int32_t> next;
    /// nodes × (2N + 2), one record per node: max lo, min hi of the rows below it, then the
    /// centre c and radius r of the box around their coefficients: |(w − c)·ŷ| <= Σ r_k |ŷ_k|.
    std::vector<double> box;
    /// The search's copy of the tree and of the rows, one record per node and per row, so that a
    /// search from cold caches reads two forward streams instead of six (docs/viability.md §4).
    /// walk: per node walk_node_size(N) doubles [a | rows, max lo, min hi, t_min, t_max, c, d,
    /// r]: every row w below the node is c + t d + e with t in [t_min, t_max] and |e_k| <= r_k
    /// (a segment bound: the rows of one family bend slowly with the step n, so along the chord
    /// d they spread far more than across it). An inner node has rows = 0 and a = the node after
    /// its subtree (next); a leaf has a = its first row. walk_rows: per row walk_row_size(N)
    /// doubles [w, lo, hi]. Derived from nodes, next, box, w, lo and hi (build and load), not
    /// stored in the file.
    std::vector<double, detail::HugePageAllocator<double>> walk, walk_rows;
    int depth = 0;
    long rows() const { return static_cast<long>(lo.size()); }
  };

  /// Builds the tables (seconds at 1 ms for N = 5). progress(fraction in [0, 1]) is called from
  /// the building thread now and then. Throws rrnn::Error for invalid bounds or options.
  static std::shared_ptr<const ViabilityTable> build(
      const ViabilityBounds& bounds, const ViabilityOptions& options = {},
      const std::function<void(double)>& progress = {});
  /// Reads a table written by save(). Throws rrnn::Error when the file is missing, truncated, of
  /// another format version, or its key is not expected_key.
  static std::shared_ptr<const ViabilityTable> load(const std::string& path,
                                                    std::uint64_t expected_key);
  /// The key build(bounds, options) would give: a hash of the format version, N, h, every bound
  /// and every construction parameter (bit patterns, so equal keys mean equal inputs).
  static std::uint64_t key_for(const ViabilityBounds& bounds, const ViabilityOptions& options = {});

  /// Binary file: magic, format version, key, bounds, options, then every set. Throws
  /// rrnn::Error when the file cannot be written.
  void save(const std::string& path) const;
  /// True when this table was made from exactly these bounds and options (bit patterns): the
  /// check behind the cache, beyond the 64-bit key.
  bool made_from(const ViabilityBounds& bounds, const ViabilityOptions& options) const;

  std::uint64_t key() const { return key_; }
  /// Memory held by the rows and the tree, bytes.
  std::size_t bytes() const;
  int orders() const { return bounds_.orders; }
  double dt() const { return bounds_.dt; }
  const ViabilityBounds& bounds() const { return bounds_; }
  const ViabilityOptions& options() const { return options_; }
  int sets() const { return static_cast<int>(sets_.size()); }
  const Set& set(int i) const { return sets_[i]; }
  long rows() const;
  /// Seconds build() took (0 for a loaded table).
  double build_seconds() const { return build_seconds_; }

  /// x has N entries (θ in rad, then θ^(k) in rad/s^k). True when x lies in some S_i.
  bool contains(const double* x) const;
  bool contains(const Eigen::VectorXd& x) const;
  /// Index of a set containing x, −1 if none.
  int set_containing(const double* x) const;
  /// Throws rrnn::Error unless contains(x); the message names joint (1-based), the order, value
  /// and bound that are broken, or, inside the box, the row of the least violated set.
  void require_viable(const double* x, int joint) const;
  /// The brake of set i at x (rad/s^N), not clamped.
  double brake(int i, const double* x) const;

  // Scaling ŷ_k = (x_k − offset_k) / scale_k used by every row (offset only for k = 0).
  const Eigen::VectorXd& scale() const { return scale_; }
  double offset() const { return offset_; }
  /// An unbounded order k < N gets the virtual bound |x_k| <= scale()(k) (rad/s^k). False for
  /// the trivial tables (N = 1, or no finite bound below order N), where the filter is a clamp.
  bool has_sets() const { return !sets_.empty(); }
  std::string to_string() const;

 private:
  friend class ViabilityFilter;
  ViabilityTable() = default;
  ViabilityBounds bounds_;
  ViabilityOptions options_;
  std::uint64_t key_ = 0;
  Eigen::VectorXd scale_;  // N entries
  double offset_ = 0;      // rad, subtracted from θ
  std::vector<Set> sets_;
  double build_seconds_ = 0;
};

enum class FilterOutcome : std::uint8_t {
  Passed,      ///< u = nominal, bit-identical: x⁺ stays in a set
  Clamped,     ///< u = the admissible value closest to the nominal
  Brake,       ///< u = the current set's brake (node budget spent, or x outside its set only by
               ///< round-off, 1e-9 of a row's terms); admissible in exact arithmetic
  Infeasible,  ///< x is outside every set by more than round-off: the brake, no guarantee
};
const char* to_string(FilterOutcome outcome);

/// How often filter() gave each outcome since construction or reset_counts().
struct FilterCounts {
  std::uint64_t passed = 0, clamped = 0, brake = 0, infeasible = 0;
  std::uint64_t calls() const { return passed + clamped + brake + infeasible; }
};

/// Per-joint workspace of the filter: warm-start rows, the set the state is in, outcome counts.
/// Allocates only in its constructor; filter() is noexcept and allocation-free.
class ViabilityFilter {
 public:
  explicit ViabilityFilter(std::shared_ptr<const ViabilityTable> table);

  /// Finds the set containing x (N entries). False when x is outside every set.
  bool reset(const double* x) noexcept;
  /// x: the current state (N entries, inside the viable set); u_nominal: θ^(N) wanted
  /// (rad/s^N); u: the admissible θ^(N) to hold over the next step.
  FilterOutcome filter(const double* x, double u_nominal, double& u) noexcept;
  /// The same answer by a flat scan of every row (reference for tests; slow).
  FilterOutcome filter_flat(const double* x, double u_nominal, double& u) noexcept;

  /// Tree nodes plus rows tested by the last filter() call.
  long visited() const { return visited_; }
  /// Outcomes of filter() (not filter_flat()) so far: a certification asserts
  /// counts().infeasible == 0. Not cleared by reset().
  const FilterCounts& counts() const { return counts_; }
  void reset_counts() { counts_ = {}; }
  int current_set() const { return current_; }
  /// Budget of visited() per call (default 650); beyond it filter() returns the current set's
  /// brake, which is admissible. It bounds the visits, and so the time: about 7 ns per visit
  /// from a warm cache and 9.5 ns from a cold one at N = 5 in the heaviest state a search found
  /// (nearly every row violated; docs/viability.md §5), so 7 joints stay below 50 µs. At N = 5,
  /// circle bounds, a drive pressing against the angle bounds runs out on 4 of 210 000 calls at
  /// 1 ms and on 59 at 10 ms.
  void set_budget(long budget) { budget_ = budget; }
  long budget() const { return budget_; }
  const ViabilityTable& table() const { return *table_; }

 private:
  template <bool Flat>
  FilterOutcome run(const double* x, double u_nominal, double& u) noexcept;
  template <bool Flat>
  bool clamp_in_set(int set, double lo, double hi, double u_nom, bool trusted, double& best,
                    bool& touched) noexcept;
  template <bool Flat, int N>
  bool clamp_n(int set, double lo, double hi, double u_nom, bool trusted, double& best,
               bool& touched) noexcept;
  bool narrow(const double* w, double row_lo, double row_hi, double& lo, double& hi) const noexcept;
  int tighten(const double* w, double row_lo, double row_hi, double un, double& lo, double& hi,
              double& uc) noexcept;
  void scaled_parts(const double* x) noexcept;

  std::shared_ptr<const ViabilityTable> table_;
  int n_ = 1;
  int current_ = -1;
  long visited_ = 0;
  long budget_ = 650;
  bool over_budget_ = false;
  double gap_ = 0;    // how empty (in units of b_N) the last set's interval came out
  double u_max_ = 0;  // b_N, rad/s^N
  FilterCounts counts_;
  std::vector<int> warm_;  // per set, the last binding row (−1: none)
  std::array<double, 8> y0_{}, gamma_{}, y_{};
};

/// Where viability_table() found its table.
enum class TableSource : std::uint8_t {
  Memory,  ///< alive in this process already (or pinned as recently used)
  Disk,    ///< loaded from the cache directory
  Built,   ///< built now (and stored in the cache directory when it is writable)
};
const char* to_string(TableSource source);

/// The table for these bounds and options, shared: (a) one alive in this process with the same
/// key (a map of weak pointers, thread-safe; the most recently used tables, up to 64 MiB, are
/// also kept alive), else (b) one loaded from the cache directory whose key, checksum, bounds and
/// options all match (a damaged or foreign file is a miss, never an error), else (c) built now,
/// then written to the cache directory through a temporary file and a rename. A cache directory
/// that cannot be read or written (or a full disk) is never an error: the table is still
/// returned, and viability_cache_take_warning() tells why it was not cached. progress(fraction) is
/// called only while building; an exception thrown by it ends the build and propagates, and nothing
/// is cached. Throws rrnn::Error for invalid bounds or options, as build() does.
std::shared_ptr<const ViabilityTable> viability_table(
    const ViabilityBounds& bounds, const ViabilityOptions& options = {},
    const std::function<void(double)>& progress = {}, TableSource* source = nullptr);

/// The cache directory: $RRNN_CACHE_DIR if set (set but empty: no disk cache, returns ""), else
/// $XDG_CACHE_HOME/rrnn, else $HOME/.cache/rrnn ("" when neither is set). Read at every call.
std::string viability_cache_dir();
/// The file viability_table() uses for this key inside viability_cache_dir().
std::string viability_cache_file(std::uint64_t key);
/// The most the cache directory's table files may hold, in bytes: $RRNN_CACHE_MAX_MB (MiB, a
/// finite number >= 0) if set and valid, else 2048 MiB. Read at every call. After storing a
/// table, viability_table() deletes the least recently used table files (by modification time,
/// which a disk hit refreshes) until the rest fit, never the one just stored, and deletes
/// temporary files a killed writer left behind more than an hour ago.
std::uintmax_t viability_cache_max_bytes();
/// The first problem this process met with the cache directory (unreadable, not creatable, not
/// writable: viability_table() then goes on without the disk cache, building what it needs), once:
/// later calls return "" (as do all when there was none), so a caller warns at most once.
std::string viability_cache_take_warning();
/// Forgets every table of this process (the weak map and the recently used ones); tables still
/// referenced elsewhere stay alive there. For tests and for freeing memory.
void viability_forget_tables();

}  // namespace rrnn
