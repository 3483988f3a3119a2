// Instructions from what is visible along a path, in two steps. route_events() finds what happens
// along the route, the same for every wording: the start (start_event), turns (turn_event),
// landmarks passed (pass_event), doorways, room changes and the stop (stop_event). word_route()
// then writes one wording: each event is worded or left out (word_start ... word_stop, with
// the Writer's templates), optional clauses are dropped to a drawn length (trim_to_budget) and
// the rest joined into sentences (join_sentences, assemble).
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

std::vector<std::string> category_words(int index) {
  const std::string name = category_name(index);
  static const std::map<std::string, std::vector<std::string>> synonyms = {
      {"nightstand", {"bedside table", "night table"}},
      {"wardrobe", {"closet", "armoire"}},
      {"dresser", {"chest of drawers"}},
      {"sink", {"basin", "washbasin"}},
      {"bathtub", {"tub", "bath"}},
      {"shower", {"shower stall", "shower cubicle"}},
      {"fridge", {"refrigerator"}},
      {"stove", {"oven", "cooker"}},
      {"counter", {"countertop", "kitchen counter"}},
      {"kitchen island", {"island"}},
      {"sofa", {"couch"}},
      {"armchair", {"easy chair", "arm chair"}},
      {"tv", {"television", "tv screen"}},
      {"dining table", {"table", "dinner table"}},
      {"chair", {"seat"}},
      {"bookshelf", {"bookcase", "shelves"}},
      {"desk", {"work desk", "writing desk"}},
      {"plant", {"potted plant", "houseplant"}},
      {"lamp", {"floor lamp", "standing lamp"}},
      {"painting", {"picture", "artwork", "framed picture"}},
      {"washing machine", {"washer"}},
      {"cabinet", {"cupboard"}},
      {"rug", {"carpet"}},
      {"mirror", {"looking glass"}},
      {"clock", {"wall clock"}},
      {"side table", {"end table"}},
      {"stool", {"bar stool"}},
      {"ottoman", {"footstool", "pouf"}},
      {"coat rack", {"coat stand"}},
      {"shoe rack", {"shoe stand"}},
      {"towel rack", {"towel rail", "towel holder"}},
      {"trash can", {"waste bin", "garbage can", "wastebasket"}},
      {"vase", {"flower vase"}},
      {"filing cabinet", {"file cabinet"}},
      {"dryer", {"tumble dryer", "clothes dryer"}},
      {"laundry basket", {"hamper", "clothes basket"}},
      {"trunk", {"storage chest"}},
  };
  std::vector<std::string> out{name};
  auto it = synonyms.find(name);
  if (it != synonyms.end()) out.insert(out.end(), it->second.begin(), it->second.end());
  return out;
}

std::vector<std::string> room_type_words(RoomType type) {
  switch (type) {
    case RoomType::Bedroom: return {"bedroom"};
    case RoomType::Bathroom: return {"bathroom", "restroom", "washroom"};
    case RoomType::Kitchen: return {"kitchen"};
    case RoomType::LivingRoom: return {"living room", "lounge", "family room", "sitting room"};
    case RoomType::DiningRoom: return {"dining room", "dining area"};
    case RoomType::Hallway: return {"hallway", "hall", "corridor"};
    case RoomType::Office: return {"office", "study"};
    case RoomType::LaundryRoom: return {"laundry room", "utility room"};
  }
  return {room_type_name(type)};
}

namespace {

enum class EventKind { Start, Turn, RoomChange, Doorway, Pass, Stop };
enum class Side { Left, Right, Ahead, Behind };

struct Event {
  EventKind kind;
  double angle = 0;  // relative turn (radians, right positive)
  int from_room = -1, to_room = -1;
  // Pass: the landmark; Turn: a landmark at the turning point; Start: an object that orients
  // the walker after the first turn; Stop: the landmark next to the goal. -1 when none.
  int object = -1;
  Side side = Side::Ahead;  // of `object`, relative to the direction walked
  int toward = -1;          // Turn: an object straight ahead once the turn is made
  bool through_door = false;
  bool crossing = false;  // RoomChange: the path leaves that room again later
  double run = 0;         // Start: metres walked before the first turn of over 30 degrees
  int node = -1;          // Turn: its position in the path
};

double heading_of(const std::array<double, 3>& a, const std::array<double, 3>& b) {
  return geom::heading_of_direction(b[0] - a[0], b[1] - a[1]);
}

double point_segment_distance(double px, double py, const std::array<double, 3>& a,
                              const std::array<double, 3>& b) {
  double dx = b[0] - a[0], dy = b[1] - a[1];
  double len2 = dx * dx + dy * dy;
  double t = len2 > 0 ? std::clamp(((px - a[0]) * dx + (py - a[1]) * dy) / len2, 0.0, 1.0) : 0.0;
  return std::hypot(px - (a[0] + t * dx), py - (a[1] + t * dy));
}

// Side of the point (x, y) seen from `from` walking along `heading`.
Side side_of(const std::array<double, 3>& from, double heading, double x, double y,
             double ahead_deg) {
  double rel = geom::wrap_to_pi(heading_of(from, {x, y, 0}) - heading);
  if (std::abs(rel) < geom::deg2rad(ahead_deg)) return Side::Ahead;
  if (std::abs(rel) > geom::deg2rad(150)) return Side::Behind;
  return rel < 0 ? Side::Left : Side::Right;
}

// Facts about an object that a description may state; each one holds in the scene.
struct ObjectFacts {
  bool wall_mounted = false, against_wall = false, in_corner = false, mid_room = false;
  int size = 0;    // +1 larger, -1 smaller than its category's nominal size, 0 neither
  int height = 0;  // the same for height alone, for things one looks up at (>= 1.5 m)
};

ObjectFacts facts_of(const House& house, const Object& o) {
  ObjectFacts f;
  const CategoryInfo& info = category(o.category);
  const Rect& r = house.rooms[static_cast<std::size_t>(o.room)].bounds;
  double gap_x = std::min(o.cx - o.sx / 2 - r.x0, r.x1 - (o.cx + o.sx / 2));
  double gap_y = std::min(o.cy - o.sy / 2 - r.y0, r.y1 - (o.cy + o.sy / 2));
  f.wall_mounted = info.elevation > 0;
  f.against_wall = !f.wall_mounted && std::min(gap_x, gap_y) < 0.15;
  f.in_corner = !f.wall_mounted && gap_x < 0.4 && gap_y < 0.4;
  f.mid_room = std::min(gap_x, gap_y) > 0.9;
  double volume = o.sx * o.sy * (o.z1 - o.z0);
  double nominal = info.width * info.depth * info.height;
  if (volume > 1.2 * nominal) f.size = 1;
  if (volume < 0.8 * nominal) f.size = -1;
  if (info.height >= 1.5 && o.z1 - o.z0 > 1.06 * info.height) f.height = 1;
  if (info.height >= 1.5 && o.z1 - o.z0 < 0.94 * info.height) f.height = -1;
  return f;
}

// Every draw from the generator is a statement of its own: C++ leaves the order in which the
// operands of `a + b` are evaluated unspecified, so two draws in one expression give a world
// that depends on the compiler. The statements keep the order the first worlds were made in.
class Writer {
 public:
  Writer(const House& house, Rng& rng) : house_(house), rng_(rng) {}
  /// Landmarks and rooms named from now on are recorded in `record`.
  void into(Instruction& record) { out_ = &record; }

  std::string pick(const std::vector<std::string>& options) { return rng_.pick(options); }
  bool chance(double p) { return rng_.bernoulli(p); }
  // The first option with probability `first`, else a uniform pick of the others.
  std::string prefer(const std::vector<std::string>& options, double first) {
    if (options.size() == 1 || chance(first)) return options.front();
    return options[static_cast<std::size_t>(
        rng_.uniform_int(1, static_cast<std::int64_t>(options.size()) - 1))];
  }

  std::string colour_word(int index) {
    std::string name = colour(index).name;
    if (name == "grey") return prefer({"grey", "gray"}, 0.6);
    return name;
  }

  // One word per room within a wording, so that "the bathroom ... the washroom" is not read
  // as two rooms.
  std::string room_word(int id) {
    auto it = room_words_.find(id);
    if (it == room_words_.end())
      it = room_words_
               .emplace(id, prefer(room_type_words(house_.rooms[static_cast<std::size_t>(id)].type),
                                   0.7))
               .first;
    return it->second;
  }
  // "the kitchen", sometimes with a visible feature: "the kitchen with the green walls", or
  // its size relative to the house's other rooms: "the large bedroom".
  std::string room(int id) {
    out_->rooms.push_back(id);
    const Room& r = house_.rooms[static_cast<std::size_t>(id)];
    double mean_area = 0;
    for (const Room& other : house_.rooms)
      mean_area += other.bounds.area() / static_cast<double>(house_.rooms.size());
    std::string size;
    if (chance(0.2)) {
      if (r.bounds.area() > 1.5 * mean_area)
        size = pick({"large ", "big ", "spacious "});
      else if (r.bounds.area() < 0.6 * mean_area)
        size = r.type == RoomType::Hallway ? pick({"narrow ", "small "})
                                           : pick({"small ", "little ", "compact "});
    }
    std::string text = "the " + size + room_word(id);
    if (chance(0.1)) {
      const std::string walls = pick({" walls", " painted walls"});
      const std::string colour = colour_word(r.wall_colour);
      text += pick({" with the ", " with "}) + colour + walls;
    } else if (chance(0.06)) {
      const std::string floor = pick({" floor", " flooring"});
      text += " with the " + colour_word(r.floor_colour) + floor;
    }
    return text;
  }
  // Entering a room of the same type as the one left: "another bedroom".
  std::string next_room(int from, int to) {
    if (from >= 0 && house_.rooms[static_cast<std::size_t>(from)].type ==
                         house_.rooms[static_cast<std::size_t>(to)].type) {
      out_->rooms.push_back(to);
      const std::string word = room_word(to);
      return pick({"another ", "the next ", "a second ", "the other "}) + word;
    }
    return room(to);
  }

  // A description of object `id` naming its category (or a synonym): colour when it
  // disambiguates (often anyway), in several orderings, sometimes its size or a true detail.
  std::string object(int id, bool allow_detail = true) {
    out_->landmarks.push_back(id);
    const Object& o = house_.objects[static_cast<std::size_t>(id)];
    int same_category = 0;
    for (const Object& other : house_.objects) same_category += other.category == o.category;
    const std::string noun = prefer(category_words(o.category), 0.6);
    const ObjectFacts facts = facts_of(house_, o);
    std::string size;
    if (facts.size != 0 && chance(0.3))
      size = facts.size > 0 ? pick({"large ", "big "}) : pick({"small ", "little "});
    else if (facts.height != 0 && chance(0.3))
      size = facts.height > 0 ? "tall " : "short ";
    std::string text;
    bool with_colour = chance(same_category > 1 ? 0.9 : 0.55);
    if (with_colour) {
      std::string c = colour_word(o.colour);
      double form = rng_.uniform();
      if (form < 0.55)
        text = "the " + size + c + " " + noun;
      else if (form < 0.67)
        text = "the " + size + noun + " that is " + c;
      else if (form < 0.76)
        text = "the " + size + noun + " which is " + c;
      else if (form < 0.85)
        text = "the " + size + c + " colored " + noun;
      else
        text = (size.empty() && !starts_with_vowel(c) ? "a " : "the ") + size + c + " " + noun;
    } else {
      text = (chance(0.8) ? "the " : (starts_with_vowel(size + noun) ? "an " : "a ")) + size + noun;
    }
    if (allow_detail && chance(0.25)) {
      std::vector<std::string> details;
      if (facts.wall_mounted)
        details.insert(details.end(),
                       {" on the wall", " hanging on the wall", " mounted on the wall"});
      if (facts.against_wall)
        details.insert(details.end(), {" against the wall", " by the wall", " up against the wall",
                                       " along the wall"});
      if (facts.in_corner)
        details.insert(details.end(),
                       {" in the corner", " in the corner of the room", " tucked in the corner"});
      if (facts.mid_room)
        details.insert(details.end(), {" in the middle of the room", " in the centre of the room",
                                       " in the center of the room"});
      if (details.empty() || chance(0.3)) {
        out_->rooms.push_back(o.room);
        const std::string room = room_word(o.room);
        details = {pick({" in the ", " inside the "}) + room};
      }
      text += pick(details);
    }
    return text;
  }

  std::string side(Side s) {
    switch (s) {
      case Side::Left:
        return pick({" on your left", " to your left", " on the left", " on your left side",
                     " at your left", " to the left", " on your left hand side",
                     " to the left of you", " off to your left"});
      case Side::Right:
        return pick({" on your right", " to your right", " on the right", " on your right side",
                     " at your right", " to the right", " on your right hand side",
                     " to the right of you", " off to your right"});
      case Side::Behind: return pick({" behind you", " at your back"});
      case Side::Ahead:
        return pick({" ahead", " ahead of you", " in front of you", " straight ahead", " up ahead",
                     " directly in front of you", " further ahead"});
    }
    return "";
  }

  std::string straight(bool first) {
    return first ? pick({"walk forward",
                         "go straight ahead",
                         "head straight",
                         "walk straight",
                         "go forward",
                         "move forward",
                         "proceed straight ahead",
                         "walk ahead",
                         "head forward",
                         "go straight",
                         "walk straight ahead",
                         "continue forward",
                         "go ahead",
                         "start walking forward",
                         "proceed forward",
                         "move ahead",
                         "advance forward",
                         "walk on ahead",
                         "move straight ahead",
                         "travel forward",
                         "walk directly ahead",
                         "go directly forward",
                         "proceed ahead",
                         "walk onward"})
                 : pick({"continue straight", "keep going straight", "go straight",
                         "walk straight ahead", "keep walking", "carry on straight",
                         "keep going forward", "continue walking", "keep heading straight",
                         "continue on", "keep moving forward", "stay straight", "continue ahead",
                         "go on straight"});
  }

  // Words for a turn of `angle` radians (right positive).
  std::string turn(double angle, bool first) {
    double deg = geom::rad2deg(angle);
    std::string dir = deg < 0 ? "left" : "right";
    double mag = std::abs(deg);
    // Within 30 degrees the low-level teacher walks on without turning (Turn events start there).
    if (mag <= 30) return straight(first);
    if (mag < 55)
      return pick({"bear " + dir, "veer slightly " + dir, "turn slightly " + dir,
                   "go slightly " + dir, "make a slight " + dir, "turn a little to the " + dir,
                   "head slightly " + dir, "veer " + dir, "turn half " + dir,
                   "curve slightly " + dir, "turn a bit " + dir, "angle " + dir,
                   "step slightly to the " + dir});
    if (mag < 140) {
      std::vector<std::string> options = {"turn " + dir,
                                          "make a " + dir,
                                          "take a " + dir,
                                          "turn to your " + dir,
                                          "go " + dir,
                                          "hang a " + dir,
                                          "swing " + dir,
                                          "go to the " + dir,
                                          "make a " + dir + " turn",
                                          "take a " + dir + " turn",
                                          "turn to the " + dir,
                                          "head " + dir,
                                          "turn towards the " + dir,
                                          "rotate to the " + dir,
                                          "pivot " + dir,
                                          "swing to the " + dir,
                                          "take the " + dir,
                                          "turn " + dir + " here"};
      if (mag > 100)
        options.insert(options.end(),
                       {"make a sharp " + dir, "turn sharply " + dir, "take a hard " + dir});
      if (!first && last_turn_ == dir)
        options.insert(options.end(), {"turn " + dir + " again", "make another " + dir});
      last_turn_ = dir;
      return pick(options);
    }
    return first ? pick({"turn around", "turn all the way around", "turn around completely",
                         "turn back", "spin around", "face the opposite direction",
                         "turn to face the other way", "turn one hundred eighty degrees",
                         "rotate to face the opposite way", "do an about face"})
                 : pick({"turn around", "make a u-turn", "double back", "turn back",
                         "reverse direction", "turn around again", "head back"});
  }

  // "about three meters" for `metres` >= 1 (rounded; steps of 0.75 m now and then).
  std::string distance(double metres) {
    static const std::vector<std::string> numbers = {"zero", "one",    "two",   "three", "four",
                                                     "five", "six",    "seven", "eight", "nine",
                                                     "ten",  "eleven", "twelve"};
    const bool steps = chance(0.35);
    const long n = std::lround(steps ? metres / 0.75 : metres);
    if (n < 1 || n >= static_cast<long>(numbers.size())) return "";
    std::string unit = steps ? (n == 1 ? " step" : " steps")
                             : (n == 1 ? pick({" meter", " metre"}) : pick({" meters", " metres"}));
    return pick({"about ", "roughly ", "around ", "approximately ", "some "}) +
           numbers[static_cast<std::size_t>(n)] + unit;
  }

  std::string through_door() {
    return pick({" through the doorway", " through the door", " through the open doorway",
                 " via the doorway", " through the entrance", " through the opening"});
  }

 private:
  static bool starts_with_vowel(const std::string& s) {
    return !s.empty() && std::string("aeiou").find(s[0]) != std::string::npos;
  }
  const House& house_;
  Rng& rng_;
  Instruction* out_ = nullptr;
  std::string last_turn_;
  std::map<int, std::string> room_words_;
};

std::string capitalise(std::string s) {
  if (!s.empty()) s[0] = static_cast<char>(std::toupper(static_cast<unsigned char>(s[0])));
  return s;
}

// ---- The route's events: what happens along a path, common to all its wordings --------------

int total_pixels(const ObjectSighting& s) {
  return s.total();
}

// Pixels in the horizon view nearest `heading` (what a walker facing it sees).
auto seen_along(double heading) {
  const auto step = static_cast<std::size_t>(geom::heading_step(heading));
  return [step](const ObjectSighting& s) { return s.pixels[step]; };
}

// One path through a house: positions, headings and sightings by position in the path.
class Route {
 public:
  Route(const House& house, const std::vector<Viewpoint>& viewpoints,
        const std::vector<std::vector<ObjectSighting>>& sightings, const SampledPath& path,
        const InstructionConfig& config)
      : house(house), config(config), viewpoints_(viewpoints), sightings_(sightings), path_(path) {
    edge_heading_.resize(edges());
    for (std::size_t k = 0; k < edges(); ++k) edge_heading_[k] = heading_of(pos(k), pos(k + 1));
  }

  const House& house;
  const InstructionConfig& config;

  std::size_t edges() const { return path_.nodes.size() - 1; }
  double start_heading() const { return path_.heading; }
  const Viewpoint& viewpoint(std::size_t k) const {
    return viewpoints_[static_cast<std::size_t>(path_.nodes[k])];
  }
  const std::array<double, 3>& pos(std::size_t k) const { return viewpoint(k).position; }
  /// Heading of edge k, from path node k to k + 1.
  double edge_heading(std::size_t k) const { return edge_heading_[k]; }
  const std::vector<ObjectSighting>& node_sightings(std::size_t k) const {
    return sightings_[static_cast<std::size_t>(path_.nodes[k])];
  }
  const Object& object_at(int id) const { return house.objects[static_cast<std::size_t>(id)]; }
  bool is_rug(int id) const { return category(object_at(id).category).name == std::string("rug"); }
  double distance_to(const Object& o, std::size_t k) const {
    return std::hypot(o.cx - pos(k)[0], o.cy - pos(k)[1]);
  }
  /// Horizontal metres of edge k.
  double edge_run(std::size_t k) const {
    return std::hypot(pos(k + 1)[0] - pos(k)[0], pos(k + 1)[1] - pos(k)[1]);
  }
  /// Heading change at node k (k >= 1), right positive.
  double turn_at(std::size_t k) const {
    return geom::wrap_to_pi(edge_heading_[k] - edge_heading_[k - 1]);
  }

  // The most visible object seen from path node k that `keep` accepts: the highest pixels(s),
  // at least `min_pixels`; ties keep the lowest object id. -1 if none.
  template <class Pixels, class Keep>
  int most_visible(std::size_t k, int min_pixels, Pixels pixels, Keep keep) const {
    int best = -1, best_pixels = 0;
    for (const ObjectSighting& s : node_sightings(k)) {
      const int p = pixels(s);
      if (p < min_pixels || p <= best_pixels || !keep(s.object, object_at(s.object))) continue;
      best = s.object;
      best_pixels = p;
    }
    return best;
  }

 private:
  const std::vector<Viewpoint>& viewpoints_;
  const std::vector<std::vector<ObjectSighting>>& sightings_;
  const SampledPath& path_;
  std::vector<double> edge_heading_;
};

// An object that orients the walker after the first turn. Preferably what the first edge heads
// at, seen in the view along it (within 4.5 m), so that the end of the turn can be seen ("turn
// left to face the sofa") rather than guessed from "left"; else the most visible object within
// 3.5 m ("with the sofa on your left"). The start is worded from the view the agent is given:
// discretized agents face the episode heading snapped to its 30-degree view (MatterSim
// newEpisode).
Event start_event(const Route& r) {
  const double heading = r.edge_heading(0);
  const double start_view =
      geom::view_heading(geom::heading_step(geom::normalize_heading(r.start_heading())));
  Event start{EventKind::Start, geom::wrap_to_pi(heading - start_view)};
  start.object = r.most_visible(0, 2 * r.config.min_landmark_pixels, seen_along(heading),
                                [&](int id, const Object& o) {
                                  return !r.is_rug(id) && r.distance_to(o, 0) <= 4.5 &&
                                         side_of(r.pos(0), heading, o.cx, o.cy, 20) == Side::Ahead;
                                });
  if (start.object < 0)
    start.object = r.most_visible(
        0, 2 * r.config.min_landmark_pixels, total_pixels,
        [&](int id, const Object& o) { return !r.is_rug(id) && r.distance_to(o, 0) <= 3.5; });
  if (start.object >= 0) {
    const Object& o = r.object_at(start.object);
    start.side = side_of(r.pos(0), heading, o.cx, o.cy, 20);
  }
  // Metres walked before the first turn of over 30 degrees.
  for (std::size_t k = 0; k < r.edges(); ++k) {
    if (k > 0 && std::abs(r.turn_at(k)) > geom::deg2rad(30)) break;
    start.run += r.edge_run(k);
  }
  return start;
}

// The turn at path node k after `run` metres without one; objects it names join `used`.
Event turn_event(const Route& r, std::size_t k, double run, std::set<int>& used) {
  Event e{EventKind::Turn, r.turn_at(k)};
  e.node = static_cast<int>(k);
  e.run = run;
  // A landmark at the turning point: seen from there and within 1.8 m of it.
  e.object =
      r.most_visible(k, r.config.min_landmark_pixels, total_pixels, [&](int id, const Object& o) {
        return !r.is_rug(id) && !used.count(id) && r.distance_to(o, k) <= 1.8;
      });
  if (e.object >= 0) used.insert(e.object);
  // What the walker faces once turned: the most visible object in the view along the new edge,
  // so the end of the turn can be seen rather than counted.
  e.toward =
      r.most_visible(k, 2 * r.config.min_landmark_pixels, seen_along(r.edge_heading(k)),
                     [&](int id, const Object& o) {
                       return !r.is_rug(id) && !used.count(id) && r.distance_to(o, k) <= 4.5 &&
                              side_of(r.pos(k), r.edge_heading(k), o.cx, o.cy, 25) == Side::Ahead;
                     });
  if (e.toward >= 0) used.insert(e.toward);
  return e;
}

// The landmark passed along edge k: seen from either end, close to the segment, not yet used.
// `object` -1 if none.
Event pass_event(const Route& r, std::size_t k, const std::set<int>& used) {
  Event e{EventKind::Pass};
  int best_pixels = 0;
  for (std::size_t end : {k, k + 1}) {
    for (const ObjectSighting& s : r.node_sightings(end)) {
      const Object& o = r.object_at(s.object);
      if (used.count(s.object)) continue;
      if (s.total() < r.config.min_landmark_pixels) continue;
      if (point_segment_distance(o.cx, o.cy, r.pos(k), r.pos(k + 1)) > r.config.landmark_reach)
        continue;
      if (r.is_rug(s.object)) continue;
      if (s.total() > best_pixels) {
        e.object = s.object;
        best_pixels = s.total();
        e.side = side_of(r.pos(k), r.edge_heading(k), o.cx, o.cy, 25);
        if (e.side == Side::Behind) e.side = Side::Ahead;  // unreachable for nearby objects
      }
    }
  }
  return e;
}

// Stop: the most visible object near the goal, if any. "Next to X" stays in the goal's room.
Event stop_event(const Route& r, int goal_room, const std::set<int>& used) {
  const std::size_t goal = r.edges();
  Event stop{EventKind::Stop};
  stop.to_room = goal_room;
  auto near_goal = [&](const Object& o, int id, double reach) {
    return !used.count(id) && r.distance_to(o, goal) <= reach &&
           (goal_room < 0 || o.room == goal_room);
  };
  // Prefer what the walker sees in front of them on arrival (the view along the last edge), as
  // an annotator watching the walk would; else the most visible object around the goal.
  stop.object =
      r.most_visible(goal, r.config.min_landmark_pixels, seen_along(r.edge_heading(goal - 1)),
                     [&](int id, const Object& o) {
                       return !r.is_rug(id) && near_goal(o, id, r.config.goal_reach + 0.6);
                     });
  if (stop.object < 0)
    stop.object = r.most_visible(
        goal, r.config.min_landmark_pixels, total_pixels,
        [&](int id, const Object& o) { return near_goal(o, id, r.config.goal_reach); });
  stop.through_door = r.viewpoint(goal).door >= 0;
  return stop;
}

// A room change is a crossing when the path leaves that room again later.
void mark_crossings(std::vector<Event>& events) {
  for (std::size_t a = 0; a < events.size(); ++a)
    for (std::size_t b = a + 1; b < events.size(); ++b)
      if (events[a].kind == EventKind::RoomChange && events[b].kind == EventKind::RoomChange &&
          events[b].from_room == events[a].to_room)
        events[a].crossing = true;
}

// Events common to all wordings, in path order; each instruction then samples and words them.
// A landmark is used by one event at most.
std::vector<Event> route_events(const Route& r) {
  std::vector<Event> events{start_event(r)};
  std::set<int> used_objects;  // the start's object is not among them: it may be named again
  int current_room = r.viewpoint(0).room;
  double since_turn = 0;  // metres walked since the last turn event (or the start)
  const std::size_t edges = r.edges();
  for (std::size_t k = 0; k < edges; ++k) {
    if (k > 0 && std::abs(r.turn_at(k)) > geom::deg2rad(30)) {
      events.push_back(turn_event(r, k, since_turn, used_objects));
      since_turn = 0;
    }
    since_turn += r.edge_run(k);
    const bool door_next = r.viewpoint(k + 1).door >= 0;
    const int next_room = r.viewpoint(k + 1).room;
    Event pass = pass_event(r, k, used_objects);
    if (pass.object >= 0 && k + 1 < edges) {
      used_objects.insert(pass.object);
      events.push_back(pass);
    }
    if (door_next && k + 1 < edges) events.push_back(Event{EventKind::Doorway});
    if (!door_next && next_room >= 0 && next_room != current_room) {
      Event e{EventKind::RoomChange};
      e.from_room = current_room;
      e.to_room = next_room;
      e.through_door = r.viewpoint(k).door >= 0;
      events.push_back(e);
      current_room = next_room;
    }
  }
  events.push_back(stop_event(r, current_room, used_objects));
  mark_crossings(events);
  return events;
}

// ---- Wording: each instruction samples the events, words them, trims and joins the clauses ---

// A clause of an instruction with what it names; `drop_weight` 0 = always kept.
struct Clause {
  Instruction words;
  double drop_weight = 0;
};

int word_count(const std::string& text) {
  return static_cast<int>(std::count(text.begin(), text.end(), ' ')) + 1;
}

// One wording of a route in the making: its clauses so far and what they name.
struct Draft {
  Draft(const House& house, const InstructionConfig& config, Rng& rng, std::size_t event_count)
      : house(house), config(config), rng(rng), w(house, rng) {
    clauses.reserve(event_count + 1);  // references to clauses stay valid while writing
    max_passes = static_cast<int>(rng.uniform_int(1, 3));
  }
  /// A new clause, into which the writer records what it names from now on.
  Instruction& add_clause(double drop_weight) {
    clauses.push_back({});
    clauses.back().drop_weight = drop_weight;
    w.into(clauses.back().words);
    return clauses.back().words;
  }

  const House& house;
  const InstructionConfig& config;
  Rng& rng;
  Writer w;
  std::vector<Clause> clauses;
  int passes = 0;  // one or two landmarks passed per instruction keeps R2R's length
  int max_passes = 0;
  std::set<int> named;  // objects this wording names already
};

// The first clause: the turn from the start view (or none), often with the object it faces or
// passes, sometimes the start room or the distance to the first turn.
void word_start(Draft& d, const Event& e, int start_room) {
  Writer& w = d.w;
  Rng& rng = d.rng;
  std::set<int>& named = d.named;
  Instruction& rec = d.add_clause(0);
  const bool straight = std::abs(e.angle) <= geom::deg2rad(30);
  rec.start_turn = straight ? 0 : (e.angle < 0 ? -1 : 1);
  std::string c = w.turn(e.angle, true);
  if (e.object >= 0 && rng.bernoulli(e.side == Side::Ahead ? 0.85 : 0.3)) {
    named.insert(e.object);
    if (e.side == Side::Ahead) {
      const std::string obj = w.object(e.object, false);
      c = straight ? w.pick({"walk towards ", "head towards ", "go toward ",
                             "make your way towards ", "walk in the direction of "}) +
                         obj
                   : c + w.pick({" to face ", " towards ", " and face "}) + obj;
    } else if (straight) {
      const std::string side = w.side(e.side);
      c = "with " + w.object(e.object, false) + side + ", " + c;
    } else {
      const std::string side = w.side(e.side);
      const std::string obj = w.object(e.object, false);
      c += w.pick({" so that ", " so ", " until "}) + obj + " is" + side;
    }
  } else if (start_room >= 0 && rng.bernoulli(0.15)) {
    const std::string room = w.room(start_room);
    c = w.pick({"starting in ", "from ", "standing in ", "beginning in "}) + room + ", " + c;
  }
  if (straight && e.object < 0 && rng.bernoulli(0.25)) {
    std::string d = w.distance(e.run);
    if (!d.empty()) c += w.pick({" ", " for ", " forward "}) + d;
  } else if (rng.bernoulli(0.06)) {
    c += w.pick({" slowly", " a little", " a few steps", " a bit"});
  }
  if (rng.bernoulli(0.12))
    c = w.pick({"first, ", "to begin, ", "okay, ", "please ", "first ", "alright, ", "to start, ",
                "ok, "}) +
        c;
  rec.text = c;
}

// Turns over 30 degrees (the low-level teacher turns at least once) are worded and never
// trimmed: a turn left out cannot be read off one forward view, and wording 30 % of slight and
// 75 % of sharp turns, trimmable, left agents guessing the route.
void word_turn(Draft& d, const Event& e) {
  Writer& w = d.w;
  Rng& rng = d.rng;
  std::set<int>& named = d.named;
  const bool slight = std::abs(e.angle) < geom::deg2rad(55);
  if (!rng.bernoulli(slight ? d.config.slight_turn_named : d.config.sharp_turn_named)) return;
  Instruction& rec = d.add_clause(0);
  rec.turns.push_back(e.node);
  std::string t = w.turn(e.angle, false);
  if (e.object >= 0 && !slight && !named.count(e.object) && rng.bernoulli(0.4)) {
    named.insert(e.object);
    std::string obj = w.object(e.object, false);
    double form = rng.uniform();
    if (form < 0.35)
      t += w.pick({" at ", " by ", " next to "}) + obj;
    else if (form < 0.6)
      t = w.pick({"when you reach ", "once you get to ", "when you get to ", "as you reach "}) +
          obj + ", " + t;
    else if (form < 0.8)
      t = "at " + obj + ", " + t;
    else
      t += w.pick({" just after ", " right after "}) + obj;
  } else if (e.toward >= 0 && !named.count(e.toward) && rng.bernoulli(0.6)) {
    named.insert(e.toward);
    const std::string obj = w.object(e.toward, false);
    t += w.pick({" towards ", " to face ", " and head towards ", " and walk towards ", " and face ",
                 " in the direction of "}) +
         obj;
  } else if (rng.bernoulli(0.2)) {
    std::string d = w.distance(e.run);
    if (!d.empty()) t = rng.bernoulli(0.5) ? "after " + d + ", " + t : t + " after " + d;
  }
  rec.text = t;
}

// A landmark passed, with its side; at most `max_passes` of them per wording.
void word_pass(Draft& d, const Event& e) {
  Writer& w = d.w;
  Rng& rng = d.rng;
  std::set<int>& named = d.named;
  if (d.passes >= d.max_passes || named.count(e.object) || !rng.bernoulli(0.7)) return;
  ++d.passes;
  named.insert(e.object);
  Instruction& rec = d.add_clause(1.5);
  std::string obj = w.object(e.object);
  if (e.side != Side::Ahead && rng.bernoulli(0.5)) {
    double form = rng.uniform();
    if (form < 0.6) {
      const std::string side = w.side(e.side);
      rec.text = w.pick({"walk past ", "go past ", "continue past ", "pass ", "walk by ",
                         "move past ", "keep walking past ", "head past ", "walk right past ",
                         "go straight past ", "pass right by ", "stroll past "}) +
                 obj + side;
    } else if (form < 0.8) {
      const std::string tail = w.pick({"", " as you walk", " as you go"});
      rec.text = "keep " + obj + w.side(e.side) + tail;
    } else {
      const std::string side = w.side(e.side);
      rec.text = w.pick({"you will pass ", "you should pass ", "you will see "}) + obj + side;
    }
  } else if (e.side == Side::Ahead && rng.bernoulli(0.5)) {
    rec.text =
        w.pick({"walk towards ", "head towards ", "go toward ", "move toward ",
                "make your way towards ", "walk in the direction of ", "aim for ",
                "walk straight towards ", "approach ", "head for ", "go in the direction of ",
                "move in the direction of ", "head over towards "}) +
        obj;
  } else {
    rec.text = w.pick({"walk past ", "go past ", "pass ", "walk by ", "go by ", "move past ",
                       "head past ", "walk alongside ", "continue beyond ", "pass by ",
                       "walk on past ", "go alongside ", "walk next to ", "go beyond "}) +
               obj;
  }
}

// A doorway ahead on the route: seen as a door frame, so "through the door" can be followed by
// looking rather than counting.
void word_doorway(Draft& d) {
  Writer& w = d.w;
  Rng& rng = d.rng;
  if (!rng.bernoulli(0.8)) return;
  d.add_clause(1.0).text =
      w.pick({"go through the doorway", "walk through the door", "head through the doorway",
              "pass through the door", "exit through the doorway", "go out the door",
              "step through the doorway", "walk to the doorway and go through it",
              "make your way through the door", "go through the door", "walk through the doorway",
              "head for the doorway", "go to the door"});
}

// Leaving one room for another: entering, crossing, walking down a hallway.
void word_room_change(Draft& d, const Event& e) {
  Writer& w = d.w;
  Rng& rng = d.rng;
  if (!rng.bernoulli(0.85)) return;
  Instruction& rec = d.add_clause(1.0);
  const bool hallway = d.house.rooms[static_cast<std::size_t>(e.to_room)].type == RoomType::Hallway;
  const std::string door = e.through_door && rng.bernoulli(0.35) ? w.through_door() : "";
  if (e.crossing && rng.bernoulli(0.3)) {
    std::string to = w.next_room(e.from_room, e.to_room);
    rec.text = w.pick({"walk through ", "go through ", "pass through ", "cross ", "walk across ",
                       "go across ", "head through ", "make your way through "}) +
               to;
  } else if (hallway && e.from_room >= 0 && rng.bernoulli(0.4)) {
    std::string to = w.room(e.to_room);
    rec.text =
        w.pick({"walk down ", "go along ", "head down ", "walk along ", "go down ", "follow ",
                "head along ", "proceed down ", "continue down ", "move along "}) +
        to;
  } else if (e.from_room >= 0 && rng.bernoulli(0.3)) {
    std::string from = w.room(e.from_room);
    std::string to = w.next_room(e.from_room, e.to_room);
    rec.text = w.pick(
        {"walk out of " + from + door + " into " + to, "leave " + from + " and enter " + to,
         "exit " + from + door + " and go into " + to, "go from " + from + door + " into " + to,
         "step out of " + from + " and into " + to, "head out of " + from + door + " into " + to,
         "leave " + from + door + " and walk into " + to, "get out of " + from + " and into " + to,
         "go out of " + from + door + " and into " + to});
  } else {
    std::string to = w.next_room(e.from_room, e.to_room);
    rec.text =
        w.pick({"enter ", "go into ", "walk into ", "head into ", "step into ", "proceed into ",
                "continue into ", "make your way into ", "move into ", "pass into ", "go inside ",
                "walk inside ", "come into ", "get into ", "head inside "}) +
        to + door;
  }
}

// "Stop next to the sofa" (the stop landmark is always in the goal's room, so "in the <room>"
// is true).
std::string stop_by_landmark(Draft& d, const Event& e) {
  Writer& w = d.w;
  Rng& rng = d.rng;
  static const std::vector<std::string> kNextTo = {"stop next to ",
                                                   "wait by ",
                                                   "stop in front of ",
                                                   "stop when you reach ",
                                                   "stop near ",
                                                   "wait next to ",
                                                   "stand beside ",
                                                   "come to a halt by ",
                                                   "your destination is next to ",
                                                   "stop right by ",
                                                   "end beside ",
                                                   "stop beside ",
                                                   "wait near ",
                                                   "stop close to ",
                                                   "halt by ",
                                                   "stand next to ",
                                                   "stop once you get to ",
                                                   "stop as soon as you reach ",
                                                   "come to a stop near ",
                                                   "finish next to ",
                                                   "wait right by ",
                                                   "the goal is beside ",
                                                   "stop just by ",
                                                   "stand near ",
                                                   "stop directly beside ",
                                                   "position yourself next to ",
                                                   "wait alongside ",
                                                   "stop alongside ",
                                                   "stand by ",
                                                   "stop by ",
                                                   "stop adjacent to ",
                                                   "wait close to ",
                                                   "stop just in front of ",
                                                   "wait in front of ",
                                                   "come to rest by "};
  std::string c;
  std::string obj = w.object(e.object, false);
  double form = rng.uniform();
  if (form < 0.8) {
    c = w.pick(kNextTo) + obj;
  } else {
    c = w.pick({"stop when you are next to ", "wait once you are beside ",
                "stop when you are close to ", "stop as you come up to "}) +
        obj;
  }
  if (e.to_room >= 0 && rng.bernoulli(0.2)) c += " in " + w.room(e.to_room);
  return c;
}

void word_stop(Draft& d, const Event& e) {
  Writer& w = d.w;
  Rng& rng = d.rng;
  Instruction& rec = d.add_clause(0);
  std::string c;
  if (e.object >= 0 && rng.bernoulli(0.85)) {
    c = stop_by_landmark(d, e);
  } else if (e.through_door) {
    c = w.pick({"stop in the doorway", "wait in the doorway", "stop at the door",
                "stand in the doorway", "stop in the door frame", "wait at the door",
                "stop at the entrance", "halt in the doorway"});
  } else if (e.to_room >= 0) {
    const std::string room = w.room(e.to_room);
    c = w.pick({"stop once you are in ", "wait in ", "stop inside ", "stop in ",
                "stop after entering ", "wait inside ", "stand in ", "halt in ",
                "stop as soon as you enter ", "come to a stop in ", "remain in ", "pause in ",
                "stay in "}) +
        room;
  } else {
    c = w.pick({"stop", "wait there", "stop there"});
  }
  rec.text = c;
  if (rng.bernoulli(0.08))
    d.add_clause(4.0).text =
        w.pick({"wait there", "that is your destination", "you are done", "you have arrived",
                "that is the goal", "stay there", "you have reached the end", "this is your stop",
                "wait for further instructions", "your task is complete", "you made it"});
}

// Length like R2R's (median about 25 words, long right tail): drop optional clauses at random
// until the wording fits a drawn word budget. Dropping only removes true statements.
void trim_to_budget(std::vector<Clause>& clauses, double median_words, Rng& rng) {
  const int budget = std::clamp(
      static_cast<int>(std::lround(std::exp(rng.normal(std::log(median_words), 0.38)))), 10, 70);
  for (;;) {
    int words = 0;
    std::vector<double> weights;
    for (const Clause& c : clauses) {
      words += word_count(c.words.text) + 1;  // + a joining word
      weights.push_back(c.drop_weight);
    }
    if (words <= budget ||
        std::all_of(weights.begin(), weights.end(), [](double x) { return x == 0; }))
      break;
    clauses.erase(clauses.begin() + static_cast<std::ptrdiff_t>(rng.categorical(weights)));
  }
}

// The clauses joined into sentences of one to three clauses.
std::string join_sentences(const std::vector<Clause>& clauses, Writer& w, Rng& rng) {
  std::string text;
  std::size_t i = 0;
  while (i < clauses.size()) {
    std::size_t len =
        std::min<std::size_t>(clauses.size() - i, static_cast<std::size_t>(rng.uniform_int(1, 3)));
    std::string sentence = clauses[i].words.text;
    if (i > 0 && rng.bernoulli(0.15))
      sentence = w.pick({"then ", "next, ", "after that, ", "now ", "from there, ", "afterwards, ",
                         "from here, ", "at that point, ", "after this, ", "continuing on, "}) +
                 sentence;
    for (std::size_t k = 1; k < len; ++k) {
      std::string joint =
          k + 1 == len
              ? w.pick({" and ", ", then ", " and then ", ", and ", ", and then ", " then "})
              : w.pick({", ", ", then "});
      sentence += joint + clauses[i + k].words.text;
    }
    if (!text.empty()) text += " ";
    text += capitalise(sentence) + ".";
    i += len;
  }
  return text;
}

// The instruction of the kept clauses: their text, and what they name (sorted, once each).
Instruction assemble(const std::vector<Clause>& clauses, std::string text) {
  Instruction ins;
  for (const Clause& c : clauses) {
    ins.landmarks.insert(ins.landmarks.end(), c.words.landmarks.begin(), c.words.landmarks.end());
    ins.rooms.insert(ins.rooms.end(), c.words.rooms.begin(), c.words.rooms.end());
    ins.turns.insert(ins.turns.end(), c.words.turns.begin(), c.words.turns.end());
  }
  ins.start_turn = clauses.front().words.start_turn;  // the start clause comes first, always kept
  ins.text = std::move(text);
  std::sort(ins.landmarks.begin(), ins.landmarks.end());
  ins.landmarks.erase(std::unique(ins.landmarks.begin(), ins.landmarks.end()), ins.landmarks.end());
  std::sort(ins.rooms.begin(), ins.rooms.end());
  ins.rooms.erase(std::unique(ins.rooms.begin(), ins.rooms.end()), ins.rooms.end());
  return ins;
}

// One wording of the route's events.
Instruction word_route(const House& house, const std::vector<Event>& events, int start_room,
                       const InstructionConfig& config, Rng& rng) {
  Draft d(house, config, rng, events.size());
  for (const Event& e : events) {
    switch (e.kind) {
      case EventKind::Start: word_start(d, e, start_room); break;
      case EventKind::Turn: word_turn(d, e); break;
      case EventKind::Pass: word_pass(d, e); break;
      case EventKind::Doorway: word_doorway(d); break;
      case EventKind::RoomChange: word_room_change(d, e); break;
      case EventKind::Stop: word_stop(d, e); break;
    }
  }
  trim_to_budget(d.clauses, config.median_words, rng);
  std::string text = join_sentences(d.clauses, d.w, rng);
  return assemble(d.clauses, std::move(text));
}

}  // namespace

std::vector<Instruction> generate_instructions(
    const House& house, const NavGraph& graph,
    const std::vector<std::vector<ObjectSighting>>& sightings, const SampledPath& path, int count,
    const InstructionConfig& config, Rng& rng) {
  VLN_CHECK(path.nodes.size() >= 2, "path with " << path.nodes.size() << " nodes");
  const Route route(house, graph.viewpoints, sightings, path, config);
  const std::vector<Event> events = route_events(route);
  std::vector<Instruction> out;
  for (int variant = 0; variant < count; ++variant)
    out.push_back(word_route(house, events, route.viewpoint(0).room, config, rng));
  return out;
}

}  // namespace vln::world
