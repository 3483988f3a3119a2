// Recipe schema: defaults, unknown keys, wrong types, --set overrides, shipped recipes parse.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>

#include "vln/core/error.hpp"
#include "vln/recipe/recipe.hpp"

using nlohmann::json;
using vln::recipe::parse_recipe;

namespace {
vln::DataError expect_error(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const vln::DataError& e) {
    return e;
  }
  ADD_FAILURE() << "no DataError thrown";
  return vln::DataError("", "", "", "");
}
}  // namespace

TEST(Recipe, DefaultsAreTheReferenceSeq2Seq) {
  auto r = parse_recipe(json::object(), "r.json");
  EXPECT_EQ(r.hidden, 512);
  EXPECT_EQ(r.word_embedding, 256);
  EXPECT_EQ(r.action_embedding, 32);
  EXPECT_EQ(r.batch_size, 100);
  EXPECT_DOUBLE_EQ(r.lr, 1e-4);
  EXPECT_DOUBLE_EQ(r.weight_decay, 5e-4);
  EXPECT_EQ(r.iters, 5000);
  EXPECT_EQ(r.max_episode_len, 20);
  EXPECT_EQ(r.max_instruction_length, 80);
  EXPECT_EQ(r.feedback, vln::recipe::Feedback::kTeacher);
  EXPECT_FALSE(r.causal);
  EXPECT_EQ(r.val_splits, (std::vector<std::string>{"val_seen", "val_unseen"}));
  EXPECT_EQ(r.resolved["train"]["lr"], 1e-4);
}

TEST(Recipe, UnknownKeyNamesKeyAndFile) {
  auto e = expect_error([] { parse_recipe(json{{"train", {{"iterz", 5}}}}, "bad.json"); });
  EXPECT_EQ(e.file(), "bad.json");
  EXPECT_EQ(e.field(), "train.iterz");
  auto s = expect_error([] { parse_recipe(json{{"trian", json::object()}}, "bad.json"); });
  EXPECT_EQ(s.field(), "trian");
}

TEST(Recipe, WrongTypeNamesKey) {
  auto e = expect_error([] { parse_recipe(json{{"train", {{"iters", "many"}}}}, "t.json"); });
  EXPECT_EQ(e.field(), "train.iters");
  EXPECT_NE(std::string(e.what()).find("expected integer"), std::string::npos) << e.what();
  auto f = expect_error([] { parse_recipe(json{{"train", {{"iters", 2.5}}}}, "t.json"); });
  EXPECT_EQ(f.field(), "train.iters");
  auto b = expect_error([] { parse_recipe(json{{"causal", {{"enabled", 1}}}}, "t.json"); });
  EXPECT_EQ(b.field(), "causal.enabled");
  auto v = expect_error([] {
    parse_recipe(json{{"train", {{"feedback", "teacher+sample"}}}}, "t.json");
  });
  EXPECT_EQ(v.field(), "train.feedback");
}

TEST(Recipe, SetOverrides) {
  auto r = parse_recipe(
      json::object(), "r.json",
      {"train.iters=200", "train.feedback=sample", "causal.alpha=2", "causal.enabled=true",
       "data.features=synthetic", "name=123", "data.val_splits=[\"val_unseen\"]"});
  EXPECT_EQ(r.iters, 200);
  EXPECT_EQ(r.feedback, vln::recipe::Feedback::kSample);
  EXPECT_DOUBLE_EQ(r.causal_alpha, 2.0);
  EXPECT_TRUE(r.causal);
  EXPECT_EQ(r.name, "123");
  EXPECT_EQ(r.val_splits, (std::vector<std::string>{"val_unseen"}));
  EXPECT_TRUE(r.resolved["causal"]["alpha"].is_number_float());

  auto unknown = expect_error([] { parse_recipe(json::object(), "r", {"train.iterations=3"}); });
  EXPECT_EQ(unknown.file(), "--set");
  EXPECT_EQ(unknown.field(), "train.iterations");
  auto type = expect_error([] { parse_recipe(json::object(), "r", {"train.iters=fast"}); });
  EXPECT_EQ(type.field(), "train.iters");
  auto syntax = expect_error([] { parse_recipe(json::object(), "r", {"train.iters"}); });
  EXPECT_EQ(syntax.file(), "--set");
}

TEST(Recipe, SemanticChecks) {
  auto e = expect_error([] { parse_recipe(json{{"causal", {{"enabled", true}}}}, "c.json"); });
  EXPECT_EQ(e.field(), "causal.enabled");  // no features -> no causal module
  auto b = expect_error([] { parse_recipe(json{{"train", {{"batch_size", 0}}}}, "c.json"); });
  EXPECT_EQ(b.field(), "train.batch_size");
}

TEST(Recipe, ShippedRecipesParseAndTwinsDifferOnlyInTheModule) {
  namespace fs = std::filesystem;
  fs::path dir = fs::path(VLN_SOURCE_DIR) / "recipes";
  int count = 0;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.path().extension() != ".json") continue;
    EXPECT_NO_THROW(vln::recipe::load_recipe(entry.path().string())) << entry.path();
    ++count;
  }
  EXPECT_GE(count, 7);
  auto strip = [](json j) {
    j.erase("name");
    j["causal"].erase("enabled");
    return j;
  };
  for (auto [a, b] : {std::pair{"seq2seq", "seq2seq_causal"},
                      {"seq2seq_student", "seq2seq_student_causal"},
                      {"seq2seq_quick", "seq2seq_causal_quick"}}) {
    auto ra = vln::recipe::load_recipe((dir / (std::string(a) + ".json")).string());
    auto rb = vln::recipe::load_recipe((dir / (std::string(b) + ".json")).string());
    EXPECT_FALSE(ra.causal);
    EXPECT_TRUE(rb.causal);
    EXPECT_EQ(strip(ra.resolved), strip(rb.resolved)) << a << " vs " << b;
  }
  auto tf = vln::recipe::load_recipe((dir / "seq2seq.json").string());
  auto sf = vln::recipe::load_recipe((dir / "seq2seq_student.json").string());
  EXPECT_EQ(tf.feedback, vln::recipe::Feedback::kTeacher);
  EXPECT_EQ(sf.feedback, vln::recipe::Feedback::kSample);
  auto ref = vln::recipe::load_recipe((dir / "seq2seq_r2r_reference.json").string());
  EXPECT_EQ(ref.hidden, 512);
  EXPECT_EQ(ref.batch_size, 100);
  EXPECT_EQ(ref.iters, 5000);
}

// Issue 27: a shipped recipe moved to its plateau budget keeps its earlier budget as
// <name>_i<iters>.json, equal to it but for the name, train.iters and train.val_interval.
TEST(Recipe, EarlierBudgetsDifferFromTheShippedRecipeOnlyInTheBudget) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::path(VLN_SOURCE_DIR) / "recipes";
  auto budgetless = [](json j) {
    j.erase("name");
    j["train"].erase("iters");
    j["train"].erase("val_interval");
    return j;
  };
  int kept = 0;
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string stem = entry.path().stem().string();
    const auto at = stem.rfind("_i");
    if (at == std::string::npos ||
        stem.find_first_not_of("0123456789", at + 2) != std::string::npos || at + 2 == stem.size())
      continue;
    const auto earlier = vln::recipe::load_recipe(entry.path().string());
    const auto shipped = vln::recipe::load_recipe((dir / (stem.substr(0, at) + ".json")).string());
    EXPECT_EQ(earlier.iters, std::stoll(stem.substr(at + 2))) << stem;
    EXPECT_GT(shipped.iters, earlier.iters) << stem;
    EXPECT_EQ(budgetless(earlier.resolved), budgetless(shipped.resolved)) << stem;
    ++kept;
  }
  EXPECT_GE(kept, 17);  // Seq2Seq, follower, both speaker pairs, EnvDrop IL + RL
  EXPECT_EQ(vln::recipe::load_recipe((dir / "follower.json").string()).iters, 8000);
  EXPECT_EQ(vln::recipe::load_recipe((dir / "seq2seq.json").string()).iters, 8000);
  EXPECT_EQ(vln::recipe::load_recipe((dir / "speaker.json").string()).iters, 4000);
  EXPECT_EQ(vln::recipe::load_recipe((dir / "envdrop_il_rl.json").string()).iters, 16000);
  EXPECT_EQ(vln::recipe::load_recipe((dir / "envdrop_speaker.json").string()).iters, 4000);
}

// A number its field cannot hold is an error naming where the value came from: the recipe file
// and key, or the --set assignment.
TEST(Recipe, NumbersOutOfRangeBlameTheirSource) {
  auto big = expect_error([] { parse_recipe(json{{"train", {{"lr", 1e39}}}}, "big.json"); });
  EXPECT_EQ(big.file(), "big.json");
  EXPECT_EQ(big.field(), "train.lr");
  EXPECT_NE(std::string(big.what()).find("float range"), std::string::npos) << big.what();
  auto wide = expect_error([] {
    parse_recipe(json{{"train", {{"iters", 99999999999LL}}}}, "wide.json");
  });
  EXPECT_EQ(wide.file(), "wide.json");
  EXPECT_EQ(wide.field(), "train.iters");
  auto seed = expect_error([] {
    parse_recipe(json{{"train", {{"seed", 18446744073709551615ULL}}}}, "seed.json");
  });
  EXPECT_EQ(seed.field(), "train.seed");

  for (const std::string set : {"train.lr=1e-400", "train.lr=1e999", "train.lr=1e39",
                                "train.iters=1e999", "train.iters=4294967296"}) {
    auto e = expect_error([&] { parse_recipe(json::object(), "ok.json", {set}); });
    EXPECT_EQ(e.file(), "--set") << set << ": " << e.what();
    EXPECT_EQ(e.record(), set) << e.what();
    EXPECT_EQ(e.field(), set.substr(0, set.find('='))) << e.what();
  }
  auto under = expect_error([] { parse_recipe(json::object(), "ok.json", {"train.lr=1e-400"}); });
  EXPECT_NE(std::string(under.what()).find("underflows"), std::string::npos) << under.what();
  auto over = expect_error([] { parse_recipe(json::object(), "ok.json", {"train.lr=1e999"}); });
  EXPECT_NE(std::string(over.what()).find("overflows"), std::string::npos) << over.what();
  // Semantic checks blame the --set that gave the value, and the file otherwise.
  auto zero = expect_error([] { parse_recipe(json::object(), "ok.json", {"train.lr=0"}); });
  EXPECT_EQ(zero.file(), "--set");
  EXPECT_EQ(zero.record(), "train.lr=0");
  auto file_zero = expect_error([] { parse_recipe(json{{"train", {{"lr", 0}}}}, "zero.json"); });
  EXPECT_EQ(file_zero.file(), "zero.json");
  EXPECT_EQ(file_zero.field(), "train.lr");
  // The last --set of a key is the one blamed; a file value replaced by --set is not.
  EXPECT_NO_THROW(parse_recipe(json{{"train", {{"lr", 0}}}}, "zero.json", {"train.lr=0.1"}));
  EXPECT_DOUBLE_EQ(parse_recipe(json::object(), "ok.json", {"train.lr=3e38"}).lr, 3e38);
}

// Episode length and threads are bounded (memory per kept step; one OS thread each).
TEST(Recipe, EpisodeLengthAndThreadsAreBounded) {
  auto r =
      parse_recipe(json::object(), "ok.json", {"train.max_episode_len=1000", "train.threads=256"});
  EXPECT_EQ(r.max_episode_len, vln::recipe::kMaxEpisodeLen);
  EXPECT_EQ(r.threads, vln::recipe::kMaxThreads);
  auto len = expect_error([] {
    parse_recipe(json{{"train", {{"max_episode_len", 1000000000}}}}, "len.json");
  });
  EXPECT_EQ(len.file(), "len.json");
  EXPECT_EQ(len.field(), "train.max_episode_len");
  EXPECT_NE(std::string(len.what()).find("1 to 1000"), std::string::npos) << len.what();
  auto threads =
      expect_error([] { parse_recipe(json::object(), "ok.json", {"train.threads=100000"}); });
  EXPECT_EQ(threads.file(), "--set");
  EXPECT_EQ(threads.field(), "train.threads");
  EXPECT_NE(std::string(threads.what()).find("1 to 256"), std::string::npos) << threads.what();
  EXPECT_NE(vln::recipe::recipe_schema_markdown().find("1 to 1000"), std::string::npos);
}

// docs/recipes.md holds the schema table as vln_train --schema prints it (regenerate it from
// there when a key changes).
TEST(Recipe, DocsHoldTheSchemaTable) {
  std::ifstream in(std::string(VLN_SOURCE_DIR) + "/docs/recipes.md");
  ASSERT_TRUE(in) << "docs/recipes.md";
  const std::string docs((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(docs.find(vln::recipe::recipe_schema_markdown()), std::string::npos)
      << "docs/recipes.md's key table differs from vln_train --schema";
}
