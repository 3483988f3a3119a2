#include "vln/sim/replay.hpp"

#include <limits>

#include "vln/core/error.hpp"
#include "vln/core/json.hpp"

namespace vln::sim {

namespace {

nlohmann::ordered_json viewpoint_to_json(const Viewpoint& v) {
  nlohmann::ordered_json j;
  j["viewpointId"] = v.viewpointId;
  j["ix"] = v.ix;
  j["x"] = v.x;
  j["y"] = v.y;
  j["z"] = v.z;
  j["rel_heading"] = v.rel_heading;
  j["rel_elevation"] = v.rel_elevation;
  j["rel_distance"] = v.rel_distance;
  return j;
}

double number_field(const nlohmann::json& entry, const char* key, const json::Context& ctx) {
  return json::get<double>(entry, key, ctx, "a number (radians)");
}

// The index as an int without wrapping (2^32 must not become 0); out-of-list indices that fit
// are left to makeAction, which records them as a rejected action, as MatterSim throws.
int action_index(const nlohmann::json& value, const std::string& source, const std::string& record,
                 const std::string& field) {
  constexpr std::int64_t kMin = std::numeric_limits<int>::min(),
                         kMax = std::numeric_limits<int>::max();
  const bool fits = value.is_number_unsigned()
                        ? value.get<std::uint64_t>() <= static_cast<std::uint64_t>(kMax)
                        : value.get<std::int64_t>() >= kMin && value.get<std::int64_t>() <= kMax;
  if (!fits)
    throw DataError(source, record, field,
                    "action index " + value.dump() + " is out of range (expected 0.." +
                        std::to_string(std::numeric_limits<int>::max()) +
                        ", an index into navigableLocations)");
  return value.get<int>();
}

// Index of an included viewpoint of a known scan; otherwise a DataError naming the field.
std::size_t checked_viewpoint(const graph::NavGraphSet& graphs, const std::string& scan,
                              const std::string& viewpoint, const json::Context& ctx) {
  if (!graphs.has_scan(scan))
    throw DataError(ctx.file, ctx.record, "scanId",
                    "unknown scan '" + scan + "' (not in " + graphs.dir() + "/scans.txt)");
  const graph::ScanGraph& graph = graphs.scan(scan);
  const auto ix = graph.index(viewpoint);
  if (!ix)
    throw DataError(ctx.file, ctx.record, "viewpointId",
                    "unknown viewpoint '" + viewpoint + "' in scan " + scan);
  if (!graph.included(*ix))
    throw DataError(ctx.file, ctx.record, "viewpointId",
                    "viewpoint '" + viewpoint + "' is excluded from the connectivity graph");
  return *ix;
}

void require_array(const nlohmann::json& input, const std::string& source, const char* what) {
  if (!input.is_array())
    throw DataError(
        source, "", "",
        std::string("expected a JSON array of ") + what + ", got " + json::type_name(input));
}

nlohmann::ordered_json candidate_to_json(const PanoramaCandidate& c) {
  nlohmann::ordered_json j;
  j["viewpointId"] = c.viewpointId;
  j["pointId"] = c.pointId;
  j["idx"] = c.idx;
  j["heading"] = c.heading;
  j["elevation"] = c.elevation;
  j["normalized_heading"] = c.normalized_heading;
  j["distance"] = c.angular_distance;  // EnvDrop's 'distance' is the angular one
  return j;
}

}  // namespace

nlohmann::ordered_json state_to_json(const SimState& state) {
  nlohmann::ordered_json j;
  j["scanId"] = state.scanId;
  j["step"] = state.step;
  j["viewIndex"] = state.viewIndex;
  j["heading"] = state.heading;
  j["elevation"] = state.elevation;
  j["location"] = viewpoint_to_json(state.location);
  auto nav = nlohmann::ordered_json::array();
  for (const auto& v : state.navigableLocations) nav.push_back(viewpoint_to_json(v));
  j["navigableLocations"] = std::move(nav);
  return j;
}

nlohmann::ordered_json replay_episodes(std::shared_ptr<const NavigableCache> cache,
                                       const nlohmann::json& input, const std::string& source) {
  require_array(input, source, "episodes");
  struct Action {
    int index;
    double heading, elevation;
  };
  // Validate the whole file first so a malformed entry is reported before any work.
  std::vector<std::vector<Action>> actions(input.size());
  for (std::size_t e = 0; e < input.size(); ++e) {
    const auto& entry = input[e];
    const json::Context ctx{source, "entry " + std::to_string(e)};
    json::get<std::string>(entry, "scanId", ctx, "a string");
    json::get<std::string>(entry, "viewpointId", ctx, "a string");
    number_field(entry, "heading", ctx);
    number_field(entry, "elevation", ctx);
    auto it = entry.find("actions");
    if (it == entry.end())
      throw DataError(source, ctx.record, "actions",
                      "missing (expected a list of [index, heading, elevation])");
    if (!it->is_array())
      throw DataError(source, ctx.record, "actions",
                      std::string("expected a list of [index, heading, elevation], got ") +
                          json::type_name(*it));
    for (std::size_t a = 0; a < it->size(); ++a) {
      const auto& act = (*it)[a];
      const std::string field = "actions[" + std::to_string(a) + "]";
      if (!act.is_array() || act.size() != 3 || !act[0].is_number_integer() ||
          !act[1].is_number() || !act[2].is_number())
        throw DataError(
            source, ctx.record, field,
            "expected [index (integer), heading (number), elevation (number)], got " + act.dump());
      actions[e].push_back({action_index(act[0], source, ctx.record, field + "[0]"),
                            act[1].get<double>(), act[2].get<double>()});
    }
  }

  Simulator sim(std::move(cache), 1);
  nlohmann::ordered_json out = nlohmann::ordered_json::array();
  for (std::size_t e = 0; e < input.size(); ++e) {
    const auto& entry = input[e];
    const std::string record = "entry " + std::to_string(e);
    const std::string scan = entry.at("scanId").get<std::string>();
    const std::string viewpoint = entry.at("viewpointId").get<std::string>();
    checked_viewpoint(sim.cache().graphs(), scan, viewpoint, {source, record});
    sim.newEpisode(0, scan, viewpoint, entry.at("heading").get<double>(),
                   entry.at("elevation").get<double>());
    nlohmann::ordered_json result = nlohmann::ordered_json::parse(entry.dump());
    auto states = nlohmann::ordered_json::array();
    states.push_back(state_to_json(sim.state(0)));
    for (const Action& a : actions[e]) {
      try {
        sim.makeAction(0, a.index, a.heading, a.elevation);
        states.push_back(state_to_json(sim.state(0)));
      } catch (const DataError& err) {
        auto s = state_to_json(sim.state(0));
        s["error"] = err.what();
        states.push_back(std::move(s));
      }
    }
    result["states"] = std::move(states);
    out.push_back(std::move(result));
  }
  return out;
}

nlohmann::ordered_json candidate_lists(const PanoramaCache& panorama, const nlohmann::json& input,
                                       const std::string& source) {
  require_array(input, source, "{\"scanId\", \"viewpointId\", \"viewIndex\"} entries");
  struct Query {
    std::string scan;
    std::size_t ix;
    int view;
  };
  std::vector<Query> queries;
  for (std::size_t e = 0; e < input.size(); ++e) {
    const auto& entry = input[e];
    const json::Context ctx{source, "entry " + std::to_string(e)};
    Query q;
    q.scan = json::get<std::string>(entry, "scanId", ctx, "a string");
    const auto viewpoint = json::get<std::string>(entry, "viewpointId", ctx, "a string");
    const auto view = entry.find("viewIndex");
    if (view == entry.end() || !view->is_number_integer() || view->get<std::int64_t>() < 0 ||
        view->get<std::int64_t>() >= geom::kViewCount)
      throw DataError(source, ctx.record, "viewIndex",
                      std::string("expected an integer view index 0..35, got ") +
                          (view == entry.end() ? "nothing" : view->dump()));
    q.view = view->get<int>();
    q.ix = checked_viewpoint(panorama.navigable().graphs(), q.scan, viewpoint, ctx);
    queries.push_back(std::move(q));
  }
  nlohmann::ordered_json out = nlohmann::ordered_json::array();
  std::vector<PanoramaCandidate> candidates;
  for (std::size_t e = 0; e < input.size(); ++e) {
    panorama.candidates(queries[e].scan, queries[e].ix, queries[e].view, candidates);
    nlohmann::ordered_json result = nlohmann::ordered_json::parse(input[e].dump());
    auto list = nlohmann::ordered_json::array();
    for (const auto& c : candidates) list.push_back(candidate_to_json(c));
    result["candidates"] = std::move(list);
    out.push_back(std::move(result));
  }
  return out;
}

}  // namespace vln::sim
