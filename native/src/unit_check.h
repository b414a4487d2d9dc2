#pragma once
/// \file unit_check.h
/// What the core's unit-test executables (native/src/*_test.cpp, run by tests/test_native_units.py)
/// share: checks that count failures and print the first few, and the report that ends a run.

#include <cstdio>

namespace sb::unit {

/// The failures of this run so far.
inline int& failures() {
    static int count = 0;
    return count;
}

/// Counts a failed check (and prints the first 20).
inline void check(bool condition, const char* what, int trial) {
    if (condition) return;
    if (++failures() <= 20) std::printf("FAIL %s (trial %d)\n", what, trial);
}

/// Reports the run: the exit status, 0 when every check passed.
inline int finish(const char* name) {
    if (failures()) {
        std::printf("%d failures\n", failures());
        return 1;
    }
    std::printf("%s: all checks passed\n", name);
    return 0;
}

}  // namespace sb::unit
