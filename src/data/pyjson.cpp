#include "vln/data/pyjson.hpp"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "vln/core/error.hpp"

namespace vln::data::pyjson {

std::string format_float(double value) {
  VLN_CHECK(std::isfinite(value), "cannot write a non-finite number to JSON: " << value);
  if (value == 0.0) return std::signbit(value) ? "-0.0" : "0.0";
  // Shortest round-trip digits in scientific form "d.ddde[+-]x", then re-laid out as Python's
  // float_repr does (digits, decimal point position).
  char buf[64];
  auto res = std::to_chars(buf, buf + sizeof(buf), value, std::chars_format::scientific);
  VLN_CHECK(res.ec == std::errc(), "to_chars failed");
  std::string sci(buf, res.ptr);
  bool negative = sci[0] == '-';
  std::size_t pos = negative ? 1 : 0;
  std::size_t epos = sci.find('e');
  std::string digits;
  for (std::size_t i = pos; i < epos; ++i)
    if (sci[i] != '.') digits += sci[i];
  int exponent = std::atoi(sci.c_str() + epos + 1);
  int decpt = exponent + 1;  // value = 0.d1d2... * 10^decpt
  std::string out = negative ? "-" : "";
  int ndigits = static_cast<int>(digits.size());
  if (decpt > -4 && decpt <= 16) {
    if (decpt <= 0) {
      out += "0.";
      out.append(static_cast<std::size_t>(-decpt), '0');
      out += digits;
    } else if (decpt >= ndigits) {
      out += digits;
      out.append(static_cast<std::size_t>(decpt - ndigits), '0');
      out += ".0";
    } else {
      out += digits.substr(0, static_cast<std::size_t>(decpt));
      out += '.';
      out += digits.substr(static_cast<std::size_t>(decpt));
    }
  } else {
    out += digits[0];
    if (ndigits > 1) {
      out += '.';
      out += digits.substr(1);
    }
    int e = decpt - 1;
    char ebuf[16];
    std::snprintf(ebuf, sizeof(ebuf), "e%c%02d", e < 0 ? '-' : '+', e < 0 ? -e : e);
    out += ebuf;
  }
  return out;
}

namespace {
void append_u16(std::string& out, unsigned code) {
  char buf[8];
  std::snprintf(buf, sizeof(buf), "\\u%04x", code & 0xFFFFu);
  out += buf;
}
}  // namespace

void append_string(std::string& out, const std::string& text) {
  out += '"';
  const auto* s = reinterpret_cast<const unsigned char*>(text.data());
  std::size_t n = text.size();
  for (std::size_t i = 0; i < n;) {
    unsigned char c = s[i];
    if (c < 0x80) {
      switch (c) {
        case '"': out += "\\\""; break;
        case '\\': out += "\\\\"; break;
        case '\n': out += "\\n"; break;
        case '\r': out += "\\r"; break;
        case '\t': out += "\\t"; break;
        case '\b': out += "\\b"; break;
        case '\f': out += "\\f"; break;
        default:
          if (c < 0x20 || c == 0x7f) append_u16(out, c);
          else out += static_cast<char>(c);
      }
      ++i;
      continue;
    }
    // Decode one UTF-8 sequence.
    int len = (c >> 5) == 0x6 ? 2 : (c >> 4) == 0xE ? 3 : (c >> 3) == 0x1E ? 4 : 0;
    unsigned code = len == 2 ? (c & 0x1Fu) : len == 3 ? (c & 0x0Fu) : (c & 0x07u);
    bool valid = len > 0 && i + static_cast<std::size_t>(len) <= n;
    for (int k = 1; valid && k < len; ++k) {
      unsigned char cc = s[i + static_cast<std::size_t>(k)];
      if ((cc >> 6) != 0x2) valid = false;
      code = (code << 6) | (cc & 0x3Fu);
    }
    if (!valid) {
      append_u16(out, c);
      ++i;
      continue;
    }
    if (code >= 0x10000) {
      code -= 0x10000;
      append_u16(out, 0xD800 + (code >> 10));
      append_u16(out, 0xDC00 + (code & 0x3FF));
    } else {
      append_u16(out, code);
    }
    i += static_cast<std::size_t>(len);
  }
  out += '"';
}

}  // namespace vln::data::pyjson
