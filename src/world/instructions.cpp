#include "vln/world/instructions.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <map>
#include <set>

#include "vln/core/error.hpp"
#include "vln/geom/angles.hpp"

namespace vln::world {

int ObjectSighting::total() const {
  int t = 0;
  for (int p : pixels) t += p;
  return t;
}

std::vector<ObjectSighting> sightings_from_panorama(const std::vector<ViewImage>& views) {
  std::map<int, ObjectSighting> by_object;
  for (std::size_t v = 0; v < views.size(); ++v) {
    const ViewImage& view = views[v];
    int step = static_cast<int>(v % geom::kHeadingCount);
    for (std::size_t k = 0; k < view.object.size(); ++k) {
      int id = view.object[k];
      if (id < 0) continue;
      auto [it, inserted] = by_object.try_emplace(id);
      ObjectSighting& s = it->second;
      if (inserted) {
        s.object = id;
        s.min_depth = view.depth[k];
      }
      ++s.pixels[static_cast<std::size_t>(step)];
      s.min_depth = std::min(s.min_depth, view.depth[k]);
    }
  }
  std::vector<ObjectSighting> out;
  for (auto& [id, s] : by_object) out.push_back(s);
  return out;
}

namespace {

enum class EventKind { Start, Turn, RoomChange, Pass, Stop };
enum class Side { Left, Right, Ahead };

struct Event {
  EventKind kind;
  double angle = 0;        // relative turn (radians, right positive)
  int from_room = -1, to_room = -1;
  int object = -1;         // landmark
  Side side = Side::Ahead;
  bool through_door = false;
};

double heading_of(const std::array<double, 3>& a, const std::array<double, 3>& b) {
  return geom::normalize_heading(std::atan2(b[0] - a[0], b[1] - a[1]));
}

double point_segment_distance(double px, double py, const std::array<double, 3>& a,
                              const std::array<double, 3>& b) {
  double dx = b[0] - a[0], dy = b[1] - a[1];
  double len2 = dx * dx + dy * dy;
  double t = len2 > 0 ? std::clamp(((px - a[0]) * dx + (py - a[1]) * dy) / len2, 0.0, 1.0) : 0.0;
  return std::hypot(px - (a[0] + t * dx), py - (a[1] + t * dy));
}

class Writer {
 public:
  Writer(const House& house, Rng& rng) : house_(house), rng_(rng) {}

  std::string pick(const std::vector<std::string>& options) { return rng_.pick(options); }

  std::string room(int id, std::vector<int>& rooms) {
    rooms.push_back(id);
    return std::string("the ") + room_type_name(house_.rooms[static_cast<std::size_t>(id)].type);
  }
  // Entering a room of the same type as the one left: "another bedroom".
  std::string next_room(int from, int to, std::vector<int>& rooms) {
    if (from >= 0 && house_.rooms[static_cast<std::size_t>(from)].type ==
                         house_.rooms[static_cast<std::size_t>(to)].type) {
      rooms.push_back(to);
      return pick({"another ", "the next ", "a second "}) +
             std::string(room_type_name(house_.rooms[static_cast<std::size_t>(to)].type));
    }
    return room(to, rooms);
  }

  // "the red sofa" / "the sofa"; colour kept when it disambiguates, and often anyway.
  std::string object(int id, std::vector<int>& landmarks) {
    landmarks.push_back(id);
    const Object& o = house_.objects[static_cast<std::size_t>(id)];
    int same_category = 0;
    for (const Object& other : house_.objects) same_category += other.category == o.category;
    std::string name = category(o.category).name;
    bool with_colour = same_category > 1 ? rng_.bernoulli(0.9) : rng_.bernoulli(0.55);
    std::string article = "the ";
    if (with_colour) name = std::string(colour(o.colour).name) + " " + name;
    return article + name;
  }

  std::string turn(double angle, bool first) {
    double deg = geom::rad2deg(angle);
    bool left = deg < 0;
    std::string dir = left ? "left" : "right";
    double mag = std::abs(deg);
    if (mag < 25) {
      return first ? pick({"walk forward", "go straight ahead", "head straight", "walk straight",
                           "go forward", "move forward", "proceed straight ahead",
                           "walk ahead", "head forward"})
                   : pick({"continue straight", "keep going straight", "go straight",
                           "walk straight ahead"});
    }
    if (mag < 55) return pick({"bear " + dir, "veer slightly " + dir, "turn slightly " + dir,
                               "go slightly " + dir});
    if (mag < 140)
      return pick({"turn " + dir, "make a " + dir, "take a " + dir, "turn to your " + dir,
                   "go " + dir, "hang a " + dir, "make a sharp " + dir, "swing " + dir,
                   "turn " + dir + " again", "go to the " + dir});
    return first ? pick({"turn around", "turn all the way around", "turn around completely"})
                 : pick({"turn around", "make a u-turn", "double back"});
  }

  std::string side_phrase(Side side) {
    if (side == Side::Left) return pick({" on your left", " to your left", " on the left"});
    if (side == Side::Right) return pick({" on your right", " to your right", " on the right"});
    return "";
  }

 private:
  const House& house_;
  Rng& rng_;
};

std::string capitalise(std::string s) {
  if (!s.empty()) s[0] = static_cast<char>(std::toupper(static_cast<unsigned char>(s[0])));
  return s;
}

}  // namespace

std::vector<Instruction> generate_instructions(
    const House& house, const NavGraph& graph,
    const std::vector<std::vector<ObjectSighting>>& sightings, const SampledPath& path, int count,
    const InstructionConfig& config, Rng& rng) {
  VLN_CHECK(path.nodes.size() >= 2, "path with " << path.nodes.size() << " nodes");
  const auto& vps = graph.viewpoints;
  auto pos = [&](std::size_t k) -> const std::array<double, 3>& {
    return vps[static_cast<std::size_t>(path.nodes[k])].position;
  };
  const std::size_t edges = path.nodes.size() - 1;
  std::vector<double> edge_heading(edges);
  for (std::size_t k = 0; k < edges; ++k) edge_heading[k] = heading_of(pos(k), pos(k + 1));

  // Events common to all wordings; each instruction then samples and words them.
  std::vector<Event> events;
  events.push_back({EventKind::Start, geom::wrap_to_pi(edge_heading[0] - path.heading)});
  int current_room = vps[static_cast<std::size_t>(path.nodes[0])].room;
  std::set<int> used_objects;
  for (std::size_t k = 0; k < edges; ++k) {
    if (k > 0) {
      double turn = geom::wrap_to_pi(edge_heading[k] - edge_heading[k - 1]);
      if (std::abs(turn) > geom::deg2rad(40)) events.push_back({EventKind::Turn, turn});
    }
    // Landmark passed along edge k: seen from either end, close to the segment.
    int best = -1, best_pixels = 0;
    Side best_side = Side::Ahead;
    for (std::size_t end : {k, k + 1}) {
      for (const ObjectSighting& s : sightings[static_cast<std::size_t>(path.nodes[end])]) {
        const Object& o = house.objects[static_cast<std::size_t>(s.object)];
        if (used_objects.count(s.object)) continue;
        if (s.total() < config.min_landmark_pixels) continue;
        if (point_segment_distance(o.cx, o.cy, pos(k), pos(k + 1)) > config.landmark_reach) continue;
        if (category(o.category).name == std::string("rug")) continue;
        if (s.total() > best_pixels) {
          best = s.object;
          best_pixels = s.total();
          double rel = geom::wrap_to_pi(heading_of(pos(k), {o.cx, o.cy, 0}) - edge_heading[k]);
          best_side = std::abs(rel) < geom::deg2rad(25) ? Side::Ahead
                                                        : (rel < 0 ? Side::Left : Side::Right);
        }
      }
    }
    bool door_next = vps[static_cast<std::size_t>(path.nodes[k + 1])].door >= 0;
    int next_room = vps[static_cast<std::size_t>(path.nodes[k + 1])].room;
    if (best >= 0 && k + 1 < edges) {
      used_objects.insert(best);
      Event e{EventKind::Pass};
      e.object = best;
      e.side = best_side;
      events.push_back(e);
    }
    if (!door_next && next_room >= 0 && next_room != current_room) {
      Event e{EventKind::RoomChange};
      e.from_room = current_room;
      e.to_room = next_room;
      e.through_door = vps[static_cast<std::size_t>(path.nodes[k])].door >= 0;
      events.push_back(e);
      current_room = next_room;
    }
  }
  // Stop: the most visible object near the goal, if any.
  Event stop{EventKind::Stop};
  stop.to_room = current_room;
  {
    const auto& goal = pos(edges);
    int best_pixels = 0;
    for (const ObjectSighting& s : sightings[static_cast<std::size_t>(path.nodes[edges])]) {
      const Object& o = house.objects[static_cast<std::size_t>(s.object)];
      if (s.total() < config.min_landmark_pixels || used_objects.count(s.object)) continue;
      if (std::hypot(o.cx - goal[0], o.cy - goal[1]) > config.goal_reach) continue;
      if (current_room >= 0 && o.room != current_room) continue;  // "next to X" stays in the room
      if (s.total() > best_pixels) {
        best_pixels = s.total();
        stop.object = s.object;
      }
    }
  }
  stop.through_door = vps[static_cast<std::size_t>(path.nodes[edges])].door >= 0;
  events.push_back(stop);

  std::vector<Instruction> out;
  for (int variant = 0; variant < count; ++variant) {
    Writer w(house, rng);
    Instruction ins;
    std::vector<std::string> clauses;
    int start_room = vps[static_cast<std::size_t>(path.nodes[0])].room;
    int passes = 0;  // one or two landmarks passed per instruction keeps R2R's length
    const int max_passes = static_cast<int>(rng.uniform_int(1, 2));
    for (const Event& e : events) {
      switch (e.kind) {
        case EventKind::Start: {
          std::string c = w.turn(e.angle, true);
          if (start_room >= 0 && rng.bernoulli(0.2))
            c = w.pick({"starting in ", "from ", "standing in "}) + w.room(start_room, ins.rooms) +
                ", " + c;
          clauses.push_back(c);
          break;
        }
        case EventKind::Turn:
          if (rng.bernoulli(std::abs(e.angle) < geom::deg2rad(55) ? 0.35 : 0.8))
            clauses.push_back(w.turn(e.angle, false));
          break;
        case EventKind::Pass: {
          if (passes >= max_passes || !rng.bernoulli(0.6)) break;
          ++passes;
          std::string obj = w.object(e.object, ins.landmarks);
          if (e.side != Side::Ahead && rng.bernoulli(0.5)) {
            clauses.push_back(w.pick({"walk past ", "go past ", "continue past ", "pass "}) + obj +
                              w.side_phrase(e.side));
          } else if (e.side == Side::Ahead && rng.bernoulli(0.5)) {
            clauses.push_back(w.pick({"walk towards ", "head towards ", "go toward "}) + obj);
          } else {
            clauses.push_back(w.pick({"walk past ", "go past ", "pass ", "walk by ", "go by ",
                                      "move past ", "head past ", "walk alongside ",
                                      "continue beyond "}) + obj);
          }
          break;
        }
        case EventKind::RoomChange: {
          if (!rng.bernoulli(0.9)) break;
          bool name_from = e.from_room >= 0 && rng.bernoulli(0.35);
          std::string to = w.next_room(e.from_room, e.to_room, ins.rooms);
          if (name_from) {
            std::string from = w.room(e.from_room, ins.rooms);
            clauses.push_back(w.pick({"walk out of " + from + " into " + to,
                                      "leave " + from + " and enter " + to,
                                      "exit " + from + " and go into " + to,
                                      "go from " + from + " into " + to}));
          } else {
            clauses.push_back(w.pick({"enter " + to, "go into " + to, "walk into " + to,
                                      "head into " + to, "step into " + to, "proceed into " + to,
                                      "continue into " + to,
                                      "walk through the doorway into " + to,
                                      "go through the door into " + to}));
          }
          break;
        }
        case EventKind::Stop: {
          std::string c;
          if (e.object >= 0 && rng.bernoulli(0.85)) {
            c = w.pick({"stop next to ", "wait by ", "stop in front of ", "stop when you reach ",
                        "stop near ", "wait next to ", "stand beside ", "come to a halt by ",
                        "your destination is next to ", "stop right by ", "end beside "}) +
                w.object(e.object, ins.landmarks);
            if (e.to_room >= 0 && rng.bernoulli(0.25)) c += " in " + w.room(e.to_room, ins.rooms);
            // (the stop landmark is always in the goal's room, so "in the <room>" is true)
          } else if (e.through_door) {
            c = w.pick({"stop in the doorway", "wait in the doorway", "stop at the door"});
          } else if (e.to_room >= 0) {
            c = w.pick({"stop once you are in ", "wait in ", "stop inside ", "stop in "}) +
                w.room(e.to_room, ins.rooms);
          } else {
            c = "stop";
          }
          clauses.push_back(c);
          break;
        }
      }
    }
    // Join clauses into sentences of one to three clauses.
    std::string text;
    std::size_t i = 0;
    while (i < clauses.size()) {
      std::size_t len = std::min<std::size_t>(clauses.size() - i,
                                              static_cast<std::size_t>(rng.uniform_int(1, 3)));
      std::string sentence = clauses[i];
      for (std::size_t k = 1; k < len; ++k) {
        std::string joint = k + 1 == len ? w.pick({" and ", ", then ", " and then ", ", and "})
                                         : w.pick({", ", ", then "});
        sentence += joint + clauses[i + k];
      }
      if (!text.empty()) text += " ";
      text += capitalise(sentence) + ".";
      i += len;
    }
    ins.text = text;
    std::sort(ins.landmarks.begin(), ins.landmarks.end());
    ins.landmarks.erase(std::unique(ins.landmarks.begin(), ins.landmarks.end()), ins.landmarks.end());
    std::sort(ins.rooms.begin(), ins.rooms.end());
    ins.rooms.erase(std::unique(ins.rooms.begin(), ins.rooms.end()), ins.rooms.end());
    out.push_back(std::move(ins));
  }
  return out;
}

}  // namespace vln::world
