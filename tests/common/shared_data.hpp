// Where the real R2R data lives for `r2r`-labelled tests (../shared/data beside the checkout,
// or -DVLN_SHARED_DATA=...), and the skip every such test starts with.
#pragma once

#include <gtest/gtest.h>

#include <string>

#include "vln/core/io.hpp"

namespace vln::test {
inline const std::string kSharedData = VLN_SHARED_DATA;
inline const std::string kSharedConnectivity = kSharedData + "/connectivity";
inline const std::string kSharedR2R = kSharedData + "/r2r";
}  // namespace vln::test

/// Skip the current test with a clear message when the real data is absent.
#define REQUIRE_SHARED_DATA()                                                                \
  do {                                                                                       \
    if (!vln::io::exists(vln::test::kSharedConnectivity + "/scans.txt"))                     \
      GTEST_SKIP() << "real data not found at " << vln::test::kSharedConnectivity            \
                   << " (../shared/data); r2r tests skipped";                                \
  } while (0)
