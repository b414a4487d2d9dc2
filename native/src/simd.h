#pragma once
/// \file simd.h
/// Portable markers for the few loops that are written to vectorise, and the AVX2 dispatch.
///
/// A kernel written to vectorise is an SB_INLINE function called through simd::dispatch<kernel>():
/// its body is compiled twice, for the architecture's baseline and for AVX2, and each call picks
/// the one the CPU supports (x86-64 with GCC or Clang on any OS; one plain version elsewhere).
/// The choice is made from cpuid here rather than with GCC's target_clones, whose ifunc resolver
/// needs the compiler runtime's __cpu_model, which zig's linker refuses in a shared library and
/// Windows and macOS lack. The kernels compute in IEEE arithmetic without contraction
/// (-ffp-contract=off), so every version gives the same results lane by lane.

#if defined(__GNUC__) || defined(__clang__)
#define SB_INLINE inline __attribute__((always_inline))
#else
#define SB_INLINE inline
#endif

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__)) && !defined(SB_NO_MULTIVERSION)
/// Whether this build has an AVX2 version of the dispatched kernels.
#define SB_AVX2_DISPATCH 1
/// Compiles a function for AVX2 (callers must check simd::cpu_has_avx2() first).
#define SB_TARGET_AVX2 __attribute__((target("avx2,popcnt")))
#else
#define SB_TARGET_AVX2
#endif

namespace sb::simd {

/// Whether this CPU and its operating system run AVX2 and POPCNT code (cpuid, and xgetbv for the
/// YMM state the OS saves); false where SB_AVX2_DISPATCH is off. Read from the CPU once.
bool cpu_has_avx2();

/// Kernel compiled for AVX2 (it is inlined here; callers check cpu_has_avx2()).
template <auto Kernel, class... Args>
SB_TARGET_AVX2 auto call_avx2(Args... args) {
    return Kernel(args...);
}

/// Kernel compiled for the architecture's baseline.
template <auto Kernel, class... Args>
auto call_baseline(Args... args) {
    return Kernel(args...);
}

/// Calls Kernel (an SB_INLINE function) in its AVX2 version where the CPU runs it, else in the
/// baseline's.
template <auto Kernel, class... Args>
SB_INLINE auto dispatch(Args... args) {
#ifdef SB_AVX2_DISPATCH
    if (cpu_has_avx2()) return call_avx2<Kernel>(args...);
#endif
    return call_baseline<Kernel>(args...);
}

}  // namespace sb::simd
