/// \file simd.cpp
/// What the CPU runs, for simd.h's dispatch.

#include "simd.h"

#ifdef SB_AVX2_DISPATCH
#include <cpuid.h>
#endif

namespace sb::simd {

namespace {

#ifdef SB_AVX2_DISPATCH
bool detect_avx2() {
    unsigned eax = 0, ebx = 0, ecx = 0, edx = 0;
    if (!__get_cpuid(1, &eax, &ebx, &ecx, &edx)) return false;
    const unsigned needed = bit_OSXSAVE | bit_AVX | bit_POPCNT;
    if ((ecx & needed) != needed) return false;
    // The OS must save the XMM and YMM registers on a context switch (XCR0 bits 1 and 2).
    unsigned xcr0_low = 0, xcr0_high = 0;
    __asm__("xgetbv" : "=a"(xcr0_low), "=d"(xcr0_high) : "c"(0));
    if ((xcr0_low & 6u) != 6u) return false;
    if (!__get_cpuid_count(7, 0, &eax, &ebx, &ecx, &edx)) return false;
    return (ebx & bit_AVX2) != 0;
}
#endif

}  // namespace

bool cpu_has_avx2() {
#ifdef SB_AVX2_DISPATCH
    // A fact of the machine, read once: the same for every scene and thread.
    static const bool has = detect_avx2();
    return has;
#else
    return false;
#endif
}

}  // namespace sb::simd
