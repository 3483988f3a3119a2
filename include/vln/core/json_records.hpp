// The fast path of the readers of files that are one JSON list of flat records (R2R splits,
// connectivity graphs, results files): nlohmann SAX events straight into the records, no DOM.
// The skeleton - the list, its objects, their keys (an unknown key's value skipped whatever it
// is; a repeated key or a missing required one declines) - is here once; a Format says what
// its keys are and takes their values. Declining (any handler returning false) is not an
// error: the caller then reads the text with its checked DOM reader, whose errors name the
// file, the record and the field. So a Format only has to accept exactly what the checked
// reader accepts, with the same values.
//
// A Format provides:
//   int field(const std::string& key)      the key's field index (0 to 31), -1 to skip it
//   unsigned required() const              a bit (1 << index) per field every record has
//   void begin_record()                    a record starts
//   bool end_record(unsigned seen)         it ended with the fields of `seen`; false declines
// and, for the events inside a field's value - `depth` counts the lists open inside that
// value (0: the value itself) -
//   bool string_value(int field, int depth, const std::string& value)
//   bool number_value(int field, int depth, double value, const std::int64_t* integer)
//       (`integer`: the token as get<std::int64_t>() reads it, null for a non-integer token)
//   bool bool_value(int field, int depth, bool value)
//   bool open_list(int field, int depth)   a list opens (depth: the lists open around it)
//   bool close_list(int field, int depth)  a list closes (depth: the lists still open)
// A null or an object inside a value declines. Strings are passed from the lexer's buffer: copy
// them (the buffer then keeps its capacity for the next token, fewer allocations than a move).
#pragma once

#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

#include "vln/core/json.hpp"

namespace vln::json {

/// A Format's field(): the index of `key` in its field names, -1 (skip) for any other key.
template <std::size_t N>
int field_index(const std::string& key, const char* const (&names)[N]) {
  for (std::size_t i = 0; i < N; ++i)
    if (key == names[i]) return static_cast<int>(i);
  return -1;
}

template <class Format>
class RecordSax {
 public:
  explicit RecordSax(Format& format) : format_(format) {}

  /// The whole list was read and every record accepted.
  bool complete() const { return state_ == State::kDone; }

  bool null() { return skip_scalar(); }
  bool boolean(bool value) {
    return value_event([&](int depth) { return format_.bool_value(field_, depth, value); });
  }
  bool number_integer(std::int64_t value) { return integer(value, static_cast<double>(value)); }
  // get<int64_t>() casts an unsigned token; get<double>() converts the unsigned value itself.
  bool number_unsigned(std::uint64_t value) {
    return integer(static_cast<std::int64_t>(value), static_cast<double>(value));
  }
  bool number_float(double value, const std::string& /*text*/) {
    return value_event(
        [&](int depth) { return format_.number_value(field_, depth, value, nullptr); });
  }
  bool string(std::string& value) {
    return value_event([&](int depth) { return format_.string_value(field_, depth, value); });
  }
  bool binary(nlohmann::json::binary_t& /*value*/) { return false; }
  bool parse_error(std::size_t /*byte*/, const std::string& /*token*/,
                   const nlohmann::json::exception& /*error*/) {
    return false;
  }

  bool start_object(std::size_t /*elements*/) {
    if (skip_.active()) return skip_open();
    if (state_ != State::kList) return false;
    format_.begin_record();
    seen_ = 0;
    state_ = State::kRecord;
    return true;
  }

  bool key(std::string& name) {
    if (skip_.active()) return true;
    if (state_ != State::kRecord) return false;
    const int field = format_.field(name);
    if (field < 0) {
      skip_.begin();
      return true;
    }
    const unsigned bit = 1u << field;
    if (seen_ & bit) return false;  // repeated key: the DOM keeps the last; let it decide
    seen_ |= bit;
    field_ = field;
    state_ = State::kValue;
    return true;
  }

  bool end_object() {
    if (skip_.active()) return skip_close();
    const unsigned required = format_.required();
    if (state_ != State::kRecord || (seen_ & required) != required) return false;
    if (!format_.end_record(seen_)) return false;
    state_ = State::kList;
    return true;
  }

  bool start_array(std::size_t /*elements*/) {
    if (skip_.active()) return skip_open();
    switch (state_) {
      case State::kStart: state_ = State::kList; return true;
      case State::kValue:
      case State::kInValue:
        if (!format_.open_list(field_, depth_)) return false;
        ++depth_;
        state_ = State::kInValue;
        return true;
      default: return false;
    }
  }

  bool end_array() {
    if (skip_.active()) return skip_close();
    switch (state_) {
      case State::kList: state_ = State::kDone; return true;
      case State::kInValue:
        --depth_;
        if (!format_.close_list(field_, depth_)) return false;
        if (depth_ == 0) state_ = State::kRecord;
        return true;
      default: return false;
    }
  }

 private:
  enum class State {
    kStart,    // before the top-level list
    kList,     // in the list, between records
    kRecord,   // in a record object, between keys
    kValue,    // the value of field_ comes next
    kInValue,  // inside the list(s) of field_'s value
    kDone,     // the top-level list has ended
  };

  // A scalar: field_'s whole value (kValue) or an element of its lists (kInValue).
  template <class Take>
  bool value_event(Take&& take) {
    if (state_ == State::kInValue) return take(depth_);
    if (state_ != State::kValue) return skip_scalar();
    state_ = State::kRecord;
    return take(0);
  }
  bool integer(std::int64_t as_integer, double as_double) {
    return value_event(
        [&](int depth) { return format_.number_value(field_, depth, as_double, &as_integer); });
  }
  // Events inside an ignored key's value; any other unexpected event declines the file.
  bool skip_scalar() {
    if (!skip_.active()) return false;
    skip_.scalar();
    return true;
  }
  bool skip_open() {
    skip_.open();
    return true;
  }
  bool skip_close() {
    skip_.close();
    return true;
  }

  Format& format_;
  State state_ = State::kStart;
  int field_ = 0;      // the key whose value is being read
  int depth_ = 0;      // lists open inside that value
  unsigned seen_ = 0;  // keys met so far in the current record
  SkippedValue skip_;
};

/// The records of `text` into `format`; false when the text is not such a list or the format
/// declined (the caller's checked reader then says why).
template <class Format>
bool read_records(std::string_view text, Format& format) {
  RecordSax<Format> sax(format);
  return nlohmann::json::sax_parse(text.begin(), text.end(), &sax) && sax.complete();
}

}  // namespace vln::json
