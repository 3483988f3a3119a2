#include "vln/study/plan.hpp"

#include <algorithm>
#include <functional>
#include <regex>
#include <set>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/json.hpp"

namespace vln::study {

using nlohmann::json;

namespace {

const std::regex kName("[A-Za-z0-9][A-Za-z0-9_.-]*");
const std::regex kRunReference(R"(\{run:([^}]*)\})");

// Reads one object's keys, refusing any it does not know.
class Fields {
 public:
  Fields(const json& object, std::string source, std::string record)
      : object_(object), source_(std::move(source)), record_(std::move(record)) {
    if (!object.is_object())
      throw DataError(source_, record_, "",
                      std::string("expected a JSON object, got ") + ::vln::json::type_name(object));
  }
  DataError error(const std::string& key, const std::string& problem) const {
    return DataError(source_, record_, key, problem);
  }
  bool has(const std::string& key) {
    known_.insert(key);
    return object_.contains(key);
  }
  const json& at(const std::string& key, json::value_t type, const char* expected) {
    if (!has(key)) throw error(key, std::string("missing (expected ") + expected + ")");
    const json& value = object_.at(key);
    const bool ok = value.type() == type ||
                    (type == json::value_t::number_integer && value.is_number_unsigned());
    if (!ok)
      throw error(key,
                  std::string("expected ") + expected + ", got " + ::vln::json::type_name(value));
    return value;
  }
  std::string string(const std::string& key, const std::string& fallback, bool required = false) {
    if (!required && !has(key)) return fallback;
    return at(key, json::value_t::string, "a string").get<std::string>();
  }
  std::vector<std::string> strings(const std::string& key, std::vector<std::string> fallback) {
    if (!has(key)) return fallback;
    std::vector<std::string> out;
    for (const auto& v : at(key, json::value_t::array, "a list of strings")) {
      if (!v.is_string()) throw error(key, "expected a list of strings");
      out.push_back(v.get<std::string>());
    }
    return out;
  }
  std::vector<std::int64_t> seeds(const std::string& key) {
    std::vector<std::int64_t> out;
    if (!has(key)) return out;
    for (const auto& v : at(key, json::value_t::array, "a list of seeds")) {
      if (!v.is_number_integer() || v.get<std::int64_t>() < 0)
        throw error(key, "expected a list of integers >= 0");
      out.push_back(v.get<std::int64_t>());
    }
    if (out.empty()) throw error(key, "expected at least one seed");
    if (std::set<std::int64_t>(out.begin(), out.end()).size() != out.size())
      throw error(key, "a seed is listed twice");
    return out;
  }
  int integer(const std::string& key, int fallback, int low, int high) {
    if (!has(key)) return fallback;
    const auto& v = at(key, json::value_t::number_integer, "an integer");
    const auto n = v.get<std::int64_t>();
    if (n < low || n > high)
      throw error(key, "expected " + std::to_string(low) + " to " + std::to_string(high) +
                           ", got " + std::to_string(n));
    return static_cast<int>(n);
  }
  /// Every key of the object was read.
  void finish() const {
    for (const auto& [key, value] : object_.items())
      if (!known_.count(key)) throw error(key, "unknown key (docs/study.md lists the plan's keys)");
  }

 private:
  const json& object_;
  std::string source_, record_;
  std::set<std::string> known_;
};

std::string checked_name(Fields& f, const std::string& key) {
  const auto name = f.string(key, "", true);
  if (!std::regex_match(name, kName))
    throw f.error(key,
                  "expected a name of letters, digits, '_', '.' and '-', got \"" + name + "\"");
  return name;
}

Arm parse_arm(const json& entry, const std::string& source, std::size_t index) {
  Fields f(entry, source, "arms[" + std::to_string(index) + "]");
  Arm arm;
  arm.name = checked_name(f, "name");
  arm.recipe = f.string("recipe", "", true);
  if (f.has("set"))
    for (const auto& [key, value] : f.at("set", json::value_t::object, "an object").items())
      arm.set.emplace_back(key, value);
  arm.seeds = f.seeds("seeds");
  f.finish();
  return arm;
}

Decoding parse_decoding(const json& entry, const std::string& source, std::size_t index) {
  Fields f(entry, source, "decodings[" + std::to_string(index) + "]");
  Decoding d;
  d.name = checked_name(f, "name");
  d.decode = f.string("decode", "greedy");
  static const std::set<std::string> modes = {"greedy", "beam", "beam_submit", "state_factored",
                                              "pragmatic"};
  if (!modes.count(d.decode))
    throw f.error("decode",
                  "expected greedy, beam, beam_submit, state_factored or pragmatic, got \"" +
                      d.decode + "\"");
  d.beam = f.integer("beam", 0, 1, 1000);
  d.arms = f.strings("arms", {});
  if (f.has("speakers"))
    for (const auto& [listener, speaker] :
         f.at("speakers", json::value_t::object, "an object {listener arm: speaker arm}").items()) {
      if (!speaker.is_string()) throw f.error("speakers", "expected arm names as values");
      d.speakers[listener] = speaker.get<std::string>();
    }
  d.search = f.string("search", d.search);
  d.lambda_split = f.string("lambda_split", d.lambda_split);
  f.finish();
  if (d.decode == "pragmatic") {
    if (d.speakers.empty())
      throw f.error("speakers",
                    "pragmatic decoding rescores with a speaker: name each "
                    "listener arm's speaker arm");
    if (!d.arms.empty()) throw f.error("arms", "pragmatic decodes the keys of speakers");
    for (const auto& [listener, speaker] : d.speakers) d.arms.push_back(listener);
  }
  if (d.decode != "greedy" && d.arms.empty())
    throw f.error("arms", "a search decodes the arms it names (a speaker arm has none)");
  if (d.search != "beam" && d.search != "state_factored")
    throw f.error("search", "expected beam or state_factored");
  return d;
}

void check_arm_exists(const Plan& plan, const std::string& name, const std::string& record,
                      const std::string& key) {
  for (const auto& a : plan.arms)
    if (a.name == name) return;
  throw DataError(plan.source, record, key, "names no arm of the plan: \"" + name + "\"");
}

// Every "{run:ARM}" names an arm, and no arm depends on itself through them.
void check_dependencies(const Plan& plan) {
  for (std::size_t i = 0; i < plan.arms.size(); ++i)
    for (const auto& ref : run_references(plan.arms[i]))
      check_arm_exists(plan, ref, "arms[" + std::to_string(i) + "]", "set");
  std::map<std::string, int> state;  // 1 visiting, 2 done
  std::function<void(const Arm&)> visit = [&](const Arm& arm) {
    state[arm.name] = 1;
    for (const auto& ref : run_references(arm)) {
      if (state[ref] == 1)
        throw DataError(plan.source, "arm " + arm.name, "set",
                        "its {run:...} references come back to it through " + ref);
      if (state[ref] == 0) visit(plan.arm(ref));
    }
    state[arm.name] = 2;
  };
  for (const auto& arm : plan.arms)
    if (state[arm.name] == 0) visit(arm);
  // A referenced arm must train every seed of the arm that uses it.
  for (const auto& arm : plan.arms)
    for (const auto& ref : run_references(arm)) {
      const auto& theirs = plan.seeds_of(plan.arm(ref));
      for (auto seed : plan.seeds_of(arm))
        if (std::find(theirs.begin(), theirs.end(), seed) == theirs.end())
          throw DataError(plan.source, "arm " + arm.name, "set",
                          ref + " has no run of seed " + std::to_string(seed));
    }
}

void check_references(const Plan& plan) {
  std::set<std::string> names;
  for (std::size_t i = 0; i < plan.arms.size(); ++i)
    if (!names.insert(plan.arms[i].name).second)
      throw DataError(plan.source, "arms[" + std::to_string(i) + "]", "name",
                      "\"" + plan.arms[i].name + "\" names two arms");
  std::set<std::string> decodings;
  for (std::size_t i = 0; i < plan.decodings.size(); ++i) {
    const auto& d = plan.decodings[i];
    const auto record = "decodings[" + std::to_string(i) + "]";
    if (!decodings.insert(d.name).second)
      throw DataError(plan.source, record, "name", "\"" + d.name + "\" names two decodings");
    for (const auto& a : d.arms) check_arm_exists(plan, a, record, "arms");
    for (const auto& [listener, speaker] : d.speakers)
      check_arm_exists(plan, speaker, record, "speakers");
  }
  for (std::size_t i = 0; i < plan.comparisons.size(); ++i) {
    const auto& c = plan.comparisons[i];
    const auto record = "comparisons[" + std::to_string(i) + "]";
    check_arm_exists(plan, c.without, record, "without");
    check_arm_exists(plan, c.with, record, "with");
    if (plan.seeds_of(plan.arm(c.without)) != plan.seeds_of(plan.arm(c.with)))
      throw DataError(plan.source, record, "with",
                      "a paired comparison needs the same seeds in both arms");
  }
}

std::vector<Comparison> parse_comparisons(Fields& f, const std::string& source) {
  std::vector<Comparison> out;
  if (!f.has("comparisons")) return out;
  std::size_t i = 0;
  for (const auto& entry : f.at("comparisons", json::value_t::array, "a list")) {
    Fields c(entry, source, "comparisons[" + std::to_string(i++) + "]");
    out.push_back({c.string("without", "", true), c.string("with", "", true)});
    c.finish();
  }
  return out;
}

void check_splits(Fields& f, const Plan& plan) {
  static const std::set<std::string> checkpoints = {"best", "last"};
  for (const auto& c : plan.checkpoints)
    if (!checkpoints.count(c)) throw f.error("checkpoints", "expected best and/or last");
  if (plan.checkpoints.empty()) throw f.error("checkpoints", "expected best and/or last");
  if (plan.report_splits.empty()) throw f.error("report_splits", "expected at least one split");
  for (const auto& s : plan.report_splits)
    if (!std::regex_match(s, kName))
      throw f.error("report_splits", "\"" + s + "\" is no split name");
}

}  // namespace

const Arm& Plan::arm(const std::string& name) const {
  for (const auto& a : arms)
    if (a.name == name) return a;
  throw DataError(source, "", "arms", "no arm named \"" + name + "\"");
}

const std::vector<std::int64_t>& Plan::seeds_of(const Arm& a) const {
  return a.seeds.empty() ? seeds : a.seeds;
}

bool Plan::decodes(const Decoding& decoding, const std::string& arm_name) const {
  return decoding.arms.empty() ||
         std::find(decoding.arms.begin(), decoding.arms.end(), arm_name) != decoding.arms.end();
}

std::vector<std::string> run_references(const Arm& arm) {
  std::vector<std::string> out;
  for (const auto& [key, value] : arm.set) {
    if (!value.is_string()) continue;
    const auto text = value.get<std::string>();
    for (std::sregex_iterator it(text.begin(), text.end(), kRunReference), end; it != end; ++it)
      if (std::find(out.begin(), out.end(), (*it)[1].str()) == out.end())
        out.push_back((*it)[1].str());
  }
  return out;
}

Plan parse_plan(const std::string& text, const std::string& source) {
  const json doc = io::parse_json(text, source);
  Fields f(doc, source, "");
  Plan plan;
  plan.source = source;
  plan.text = text;
  plan.name = checked_name(f, "name");
  plan.world = f.string("world", "", true);
  plan.protocol = f.string("protocol", "");
  plan.seeds = f.seeds("seeds");
  if (plan.seeds.empty()) throw f.error("seeds", "missing (expected a list of seeds)");
  plan.threads = f.integer("threads", 1, 1, 256);
  plan.selection_split = f.string("selection_split", plan.selection_split);
  if (plan.selection_split != "val_unseen")
    throw f.error("selection_split",
                  "the trainer selects checkpoints on val_unseen (checkpoints/best_val_unseen.pt)");
  plan.report_splits = f.strings("report_splits", plan.report_splits);
  plan.checkpoints = f.strings("checkpoints", plan.checkpoints);
  check_splits(f, plan);
  std::size_t i = 0;
  for (const auto& entry : f.at("arms", json::value_t::array, "a list of arms"))
    plan.arms.push_back(parse_arm(entry, source, i++));
  if (plan.arms.empty()) throw f.error("arms", "expected at least one arm");
  i = 0;
  if (f.has("decodings"))
    for (const auto& entry : f.at("decodings", json::value_t::array, "a list of decodings"))
      plan.decodings.push_back(parse_decoding(entry, source, i++));
  if (plan.decodings.empty()) plan.decodings.push_back(Decoding{});
  plan.comparisons = parse_comparisons(f, source);
  f.finish();
  check_references(plan);
  check_dependencies(plan);
  return plan;
}

Plan load_plan(const std::string& path) {
  return parse_plan(io::read_file(path), path);
}

}  // namespace vln::study
