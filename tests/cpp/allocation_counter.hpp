#pragma once
// Counting heap allocations on the calling thread, for the real-time tests and the benchmarks
// that must prove a call allocates nothing. This header REPLACES the global operator new/delete
// family (and, on glibc without a sanitizer, the malloc family): include it in exactly one
// translation unit of a binary. The replacements forward to malloc/free and count only while an
// AllocationCounter is armed on the calling thread, so everything else allocates as usual.
// operator new alone is not enough: Eigen's dynamic matrices allocate through std::malloc
// (Eigen/src/Core/util/Memory.h, aligned_malloc -> std::malloc), bypassing operator new, so the
// malloc family is interposed as well, forwarding to glibc's own __libc_malloc & co.
#include <cerrno>
#include <cstddef>
#include <cstdlib>
#include <new>

#if defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(memory_sanitizer) || \
    __has_feature(thread_sanitizer)
#define RRNN_TEST_SANITIZED 1
#endif
#endif
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define RRNN_TEST_SANITIZED 1
#endif
#if defined(__GLIBC__) && !defined(RRNN_TEST_SANITIZED)
#define RRNN_TEST_COUNT_MALLOC 1
#endif

namespace {

// Constant-initialised, so access needs no TLS wrapper and is safe from inside malloc.
thread_local bool g_armed = false;
thread_local long g_new_count = 0;
thread_local long g_malloc_count = 0;

inline void note_new() {
  if (g_armed) ++g_new_count;
}
inline void note_malloc() {
  if (g_armed) ++g_malloc_count;
}

void* checked_malloc(std::size_t size) {
  note_new();
  void* p = std::malloc(size == 0 ? 1 : size);
  if (!p) throw std::bad_alloc();
  return p;
}

void* checked_aligned(std::size_t size, std::size_t align) {
  note_new();
  if (align < sizeof(void*)) align = sizeof(void*);
  void* p = nullptr;
  if (posix_memalign(&p, align, size == 0 ? 1 : size) != 0) throw std::bad_alloc();
  return p;
}

// Counts allocations made on this thread while alive.
class AllocationCounter {
 public:
  AllocationCounter() {
    g_new_count = 0;
    g_malloc_count = 0;
    g_armed = true;
  }
  ~AllocationCounter() { g_armed = false; }
  AllocationCounter(const AllocationCounter&) = delete;
  AllocationCounter& operator=(const AllocationCounter&) = delete;
  void stop() { g_armed = false; }
  long operator_new() const { return g_new_count; }
  long malloc_family() const { return g_malloc_count; }
  long total() const { return g_new_count + g_malloc_count; }
};

}  // namespace

// ---- replaceable global allocation functions (must be global, not in a namespace) ----------

void* operator new(std::size_t size) { return checked_malloc(size); }
void* operator new[](std::size_t size) { return checked_malloc(size); }
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  note_new();
  return std::malloc(size == 0 ? 1 : size);
}
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept {
  note_new();
  return std::malloc(size == 0 ? 1 : size);
}
void* operator new(std::size_t size, std::align_val_t al) {
  return checked_aligned(size, static_cast<std::size_t>(al));
}
void* operator new[](std::size_t size, std::align_val_t al) {
  return checked_aligned(size, static_cast<std::size_t>(al));
}
void* operator new(std::size_t size, std::align_val_t al, const std::nothrow_t&) noexcept {
  try {
    return checked_aligned(size, static_cast<std::size_t>(al));
  } catch (...) {
    return nullptr;
  }
}
void* operator new[](std::size_t size, std::align_val_t al, const std::nothrow_t&) noexcept {
  try {
    return checked_aligned(size, static_cast<std::size_t>(al));
  } catch (...) {
    return nullptr;
  }
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t, const std::nothrow_t&) noexcept { std::free(p); }

#ifdef RRNN_TEST_COUNT_MALLOC
// glibc exports its allocator under these names too ("Replacing malloc", glibc manual), so a
// program-wide malloc can forward to it; every block still comes from, and returns to, glibc.
extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* __libc_memalign(std::size_t, std::size_t);
void __libc_free(void*);

void* malloc(std::size_t size) {
  note_malloc();
  return __libc_malloc(size);
}
void* calloc(std::size_t n, std::size_t size) {
  note_malloc();
  return __libc_calloc(n, size);
}
void* realloc(void* p, std::size_t size) {
  note_malloc();
  return __libc_realloc(p, size);
}
void free(void* p) { __libc_free(p); }
void* memalign(std::size_t align, std::size_t size) {
  note_malloc();
  return __libc_memalign(align, size);
}
void* aligned_alloc(std::size_t align, std::size_t size) {
  note_malloc();
  return __libc_memalign(align, size);
}
int posix_memalign(void** out, std::size_t align, std::size_t size) {
  note_malloc();
  if (align < sizeof(void*) || (align & (align - 1)) != 0) return EINVAL;
  void* p = __libc_memalign(align, size);
  if (!p) return ENOMEM;
  *out = p;
  return 0;
}
}  // extern "C"
#endif
