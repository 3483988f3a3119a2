// Writing JSON exactly as Python's `json` module does, so files we write can be byte-identical
// to the community's files (R2R_<split>.json was written by json.dump(indent=2) under Python 2,
// whose separators are ", " and ": "; results files are usually json.dump() defaults).
#pragma once

#include <string>

namespace vln::data::pyjson {

/// repr(float) of Python 3 / json.dumps: shortest round-trip digits; fixed notation when the
/// decimal exponent is in [-4, 16), else "d.ddde+XX" (at least two exponent digits); integral
/// values keep ".0" (3.0). Non-finite values throw vln::InternalError (JSON has no NaN).
std::string format_float(double value);

/// Append `text` (UTF-8) as a JSON string literal with ensure_ascii=True: \" \\ \n \r \t \b \f,
/// other bytes outside 0x20..0x7e as \u00xx, code points above U+FFFF as surrogate pairs, hex
/// digits lower-case. Invalid UTF-8 bytes are escaped as \u00XX of the raw byte.
void append_string(std::string& out, const std::string& text);

}  // namespace vln::data::pyjson
