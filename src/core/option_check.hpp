#pragma once
// Range checks for the validate() functions of option structs, with one wording everywhere:
// OptionError("Struct.field", "<value> is outside [lo, hi] <unit>"), "nan is not a number; expected
// [lo, hi] <unit>" for NaN and "inf is not finite; ..." for infinities. The value is printed the
// way it was given (shortest round-trip decimal), never wrapped or rounded.
#include <cmath>
#include <cstdint>
#include <string>
#include <string_view>

#include <fmt/format.h>

#include "core/error.hpp"

namespace lhvis::optcheck {

// "[lo, hi] unit", "(lo, hi] unit" (lowOpen) and so on.
inline std::string interval(double lo, double hi, std::string_view unit, bool lowOpen = false, bool highOpen = false) {
  std::string s = fmt::format("{}{}, {}{}", lowOpen ? '(' : '[', lo, hi, highOpen ? ')' : ']');
  if (!unit.empty()) s += fmt::format(" {}", unit);
  return s;
}

// A real number in the interval; NaN and infinities are refused with their own words.
inline void real(const char* field, double v, double lo, double hi, std::string_view unit, bool lowOpen = false,
                 bool highOpen = false) {
  const std::string range = interval(lo, hi, unit, lowOpen, highOpen);
  if (std::isnan(v)) throw OptionError(field, fmt::format("{} is not a number; expected {}", v, range));
  if (!std::isfinite(v)) throw OptionError(field, fmt::format("{} is not finite; expected {}", v, range));
  const bool below = lowOpen ? !(v > lo) : !(v >= lo);
  const bool above = highOpen ? !(v < hi) : !(v <= hi);
  if (below || above) throw OptionError(field, fmt::format("{} is outside {}", v, range));
}

// An integer in [lo, hi].
inline void integer(const char* field, int64_t v, int64_t lo, int64_t hi, std::string_view unit) {
  if (v < lo || v > hi)
    throw OptionError(field, fmt::format("{} is outside {}..{}{}{}", v, lo, hi, unit.empty() ? "" : " ", unit));
}

}  // namespace lhvis::optcheck
