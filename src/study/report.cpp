#include "vln/study/report.hpp"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <set>
#include <sstream>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/log.hpp"
#include "vln/data/dataset.hpp"
#include "vln/data/features.hpp"
#include "vln/eval/results.hpp"
#include "vln/graph/nav_graph.hpp"
#include "vln/viz/pictures.hpp"

namespace fs = std::filesystem;

namespace vln::study {

using nlohmann::json;

namespace {

// ---- Tables, rendered as Markdown and as HTML ------------------------------------------------

struct Table {
  std::string title, note;
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
};

std::string html_escape(const std::string& text) {
  std::string out;
  for (char c : text) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

std::string markdown(const Table& t) {
  std::ostringstream out;
  out << "### " << t.title << "\n\n|";
  for (const auto& h : t.header) out << ' ' << h << " |";
  out << "\n|";
  for (std::size_t i = 0; i < t.header.size(); ++i) out << "---|";
  out << '\n';
  for (const auto& row : t.rows) {
    out << '|';
    for (const auto& cell : row) out << ' ' << cell << " |";
    out << '\n';
  }
  if (!t.note.empty()) out << '\n' << t.note << '\n';
  return out.str() + "\n";
}

std::string html(const Table& t) {
  std::ostringstream out;
  out << "<h3>" << html_escape(t.title) << "</h3>\n<table>\n<tr>";
  for (const auto& h : t.header) out << "<th>" << html_escape(h) << "</th>";
  out << "</tr>\n";
  for (const auto& row : t.rows) {
    out << "<tr>";
    for (const auto& cell : row) out << "<td>" << html_escape(cell) << "</td>";
    out << "</tr>\n";
  }
  out << "</table>\n";
  if (!t.note.empty()) out << "<p class=\"note\">" << html_escape(t.note) << "</p>\n";
  return out.str();
}

// ---- Numbers as cells --------------------------------------------------------------------------

std::string number(double v, bool percent, bool sign = false) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(percent ? 1 : 2);
  if (sign) out << std::showpos;
  out << (percent ? 100 * v : v);
  return out.str();
}

bool is_percent(const std::string& metric, bool instructions) {
  if (instructions) return false;  // BLEU is reported x100 already
  for (const auto& m : episode_metrics())
    if (m.key == metric) return m.percent;
  return false;
}

std::string estimate_cell(const Cellwise& c, bool percent, bool sign) {
  return number(c.estimate.value, percent, sign) + " [" +
         number(c.estimate.interval.low, percent, sign) + ", " +
         number(c.estimate.interval.high, percent, sign) + "]";
}

std::string p_cell(double p) {
  std::ostringstream out;
  out << std::setprecision(2) << p;
  return out.str();
}

json estimate_json(const Cellwise& c) {
  json out = {{"value", c.estimate.value},
              {"low", c.estimate.interval.low},
              {"high", c.estimate.interval.high},
              {"seeds", c.estimate.runs},
              {"houses", c.estimate.houses},
              {"episodes", c.estimate.episodes},
              {"per_seed", c.per_seed}};
  if (c.p_value >= 0) out["sign_flip_p"] = c.p_value;
  return out;
}

// ---- What the study holds ----------------------------------------------------------------------

struct Section {
  std::size_t decoding;
  std::string checkpoint;
  std::string title;
  std::map<std::string, std::map<std::string, ArmSplit>> data;  // split -> arm -> decodes
};

std::string checkpoint_words(const std::string& checkpoint) {
  return checkpoint == "best" ? "selected checkpoint (val_unseen)" : "last checkpoint";
}

std::vector<Section> load_sections(const Study& study) {
  std::vector<Section> out;
  const auto& plan = study.plan();
  for (std::size_t d = 0; d < plan.decodings.size(); ++d)
    for (const auto& checkpoint : plan.checkpoints) {
      Section s{d, checkpoint, plan.decodings[d].name + ", " + checkpoint_words(checkpoint), {}};
      for (const auto& split : plan.report_splits)
        for (const auto& arm : plan.arms) {
          if (!plan.decodes(plan.decodings[d], arm.name)) continue;
          auto data = load_arm_split(study, arm.name, d, checkpoint, split);
          if (!data.seeds.empty()) s.data[split][arm.name] = std::move(data);
        }
      out.push_back(std::move(s));
    }
  return out;
}

const std::vector<std::string>& metric_keys(bool instructions) {
  static const std::vector<std::string> bleu = {"bleu"};
  static const std::vector<std::string> episodes = [] {
    std::vector<std::string> keys;
    for (const auto& m : episode_metrics()) keys.push_back(m.key);
    return keys;
  }();
  return instructions ? bleu : episodes;
}

std::string metric_header(const std::string& key) {
  for (const auto& m : episode_metrics())
    if (m.key == key) return m.header;
  return "BLEU";
}

// One split's table: an arm per row, then each comparison's paired difference.
Table split_table(const Study& study, const Section& section, const std::string& split,
                  bool instructions, const ReportOptions& options, json& numbers) {
  Table t;
  t.title = section.title + ": " + split + (instructions ? " (instructions, BLEU)" : "");
  t.header = {"arm", "seeds"};
  for (const auto& m : metric_keys(instructions)) t.header.push_back(metric_header(m));
  const auto& arms = section.data.at(split);
  for (const auto& arm : study.plan().arms) {
    const auto found = arms.find(arm.name);
    if (found == arms.end() || found->second.instructions != instructions) continue;
    const auto& [name, data] = *found;
    std::vector<std::string> row = {name, std::to_string(data.seeds.size())};
    for (const auto& m : metric_keys(instructions)) {
      const auto c = arm_estimate(data, m, options.bootstrap);
      row.push_back(estimate_cell(c, is_percent(m, instructions), false));
      numbers[split][name][m] = estimate_json(c);
    }
    t.rows.push_back(std::move(row));
  }
  for (const auto& comparison : study.plan().comparisons) {
    auto a = arms.find(comparison.without), b = arms.find(comparison.with);
    if (a == arms.end() || b == arms.end() || a->second.instructions != instructions) continue;
    const auto label = comparison.with + " − " + comparison.without;
    std::vector<std::string> row = {label + " (paired)", ""}, p_row = {"  its p (sign flip)", ""};
    std::size_t seeds = 0;
    for (const auto& m : metric_keys(instructions)) {
      const auto c = difference_estimate(a->second, b->second, m, options.bootstrap);
      seeds = c.per_seed.size();
      row.push_back(estimate_cell(c, is_percent(m, instructions), true));
      p_row.push_back(p_cell(c.p_value));
      numbers[split][label][m] = estimate_json(c);
    }
    row[1] = std::to_string(seeds);
    t.rows.push_back(std::move(row));
    t.rows.push_back(std::move(p_row));
  }
  t.note = instructions
               ? "mean over seeds [95 % t interval over seeds]; differences paired by seed, p: "
                 "sign-flip permutation over seeds"
               : "mean over seeds [95 % bootstrap interval: seeds, then houses, then episodes]; "
                 "rates in %, NE in metres (lower is better); differences are with minus "
                 "without, paired by seed and episode, p: sign-flip permutation over seeds";
  return t;
}

// ---- Pictures ----------------------------------------------------------------------------------

std::string png_base64(const std::string& path) {
  const auto bytes = io::read_file(path);
  return data::base64_encode(bytes.data(), bytes.size());
}

struct Picture {
  std::string path, caption;
};

// One panel: SR (routes) or BLEU (instructions) per seed of the split's arms of that kind and of
// their comparisons' differences.
viz::DotPlot dot_plot(const Study& study, const Section& section, const std::string& split,
                      bool instructions, const ReportOptions& options) {
  const auto& arms = section.data.at(split);
  const std::string metric = instructions ? "bleu" : "sr";
  const double k = instructions ? 1 : 100;
  viz::DotPlot plot{section.title + ": " + split, instructions ? "BLEU" : "SR %", {}, 0.0};
  auto group = [&](const std::string& label, const Cellwise& c) {
    viz::DotGroup g{
        label, {}, k * c.estimate.value, k * c.estimate.interval.low, k * c.estimate.interval.high};
    for (double v : c.per_seed) g.values.push_back(k * v);
    plot.groups.push_back(std::move(g));
  };
  for (const auto& arm : study.plan().arms) {
    const auto found = arms.find(arm.name);
    if (found != arms.end() && found->second.instructions == instructions)
      group(arm.name, arm_estimate(found->second, metric, options.bootstrap));
  }
  for (const auto& comparison : study.plan().comparisons) {
    auto a = arms.find(comparison.without), b = arms.find(comparison.with);
    if (a == arms.end() || b == arms.end() || a->second.instructions != instructions) continue;
    group(comparison.with + " - " + comparison.without,
          difference_estimate(a->second, b->second, metric, options.bootstrap));
  }
  return plot;
}

Picture dot_plots(const Study& study, const Section& section, const std::string& dir,
                  const ReportOptions& options) {
  std::vector<viz::DotPlot> plots;
  for (bool instructions : {false, true})
    for (const auto& split : study.plan().report_splits) {
      if (!section.data.count(split)) continue;
      auto plot = dot_plot(study, section, split, instructions, options);
      if (!plot.groups.empty()) plots.push_back(std::move(plot));
    }
  const auto& decoding = study.plan().decodings[section.decoding];
  const auto path = dir + "/seeds_" + decoding.name + "_" + section.checkpoint + ".png";
  viz::write_dot_plots_png(path, plots);
  return {path,
          "Per seed (dots), the estimate (tick) and its 95 % interval (bar); differences "
          "are with minus without: " +
              section.title};
}

// Mean over seeds of an arm's validation curve on val_unseen (SR %, or BLEU for speakers).
viz::Series validation_curve(const Study& study, const std::string& arm) {
  std::map<double, std::vector<double>> by_iter;
  std::size_t runs = 0;
  for (auto seed : study.plan().seeds_of(study.plan().arm(arm))) {
    std::ifstream in(study.run_dir(arm, seed) + "/log.jsonl");
    if (!in) continue;
    ++runs;
    for (std::string line; std::getline(in, line);) {
      const auto r = json::parse(line, nullptr, false);
      if (r.is_discarded() || r.value("type", "") != "val" || r.value("split", "") != "val_unseen")
        continue;
      const double y = r.contains("bleu") ? r["bleu"].get<double>() : 100 * r["sr"].get<double>();
      by_iter[r["iter"].get<double>()].push_back(y);
    }
  }
  viz::Series s{arm + " (" + std::to_string(runs) + " seeds; SR % or, speakers, BLEU)", {}, {}};
  for (const auto& [iter, ys] : by_iter)
    if (ys.size() == runs) s.x.push_back(iter), s.y.push_back(eval::mean(ys));
  return s;
}

std::vector<Picture> training_curves(const Study& study, const std::string& dir) {
  std::vector<Picture> out;
  const auto& comparisons = study.plan().comparisons;
  for (std::size_t i = 0; i < comparisons.size(); ++i) {
    const auto& c = comparisons[i];
    viz::Chart chart{"val_unseen during training, mean over seeds: " + c.without + " vs " + c.with,
                     "iteration",
                     "",
                     {validation_curve(study, c.without), validation_curve(study, c.with)}};
    const auto path = dir + "/curves_" + std::to_string(i) + ".png";
    viz::write_charts_png(path, {chart});
    out.push_back({path, chart.title});
  }
  return out;
}

// Episodes where the two arms' first common seed differ in success: the with-arm's wins first.
std::vector<std::size_t> contrasting_episodes(const ArmSplit& without, std::size_t a,
                                              const ArmSplit& with, std::size_t b, int count) {
  std::vector<std::size_t> wins, losses;
  const auto& sa = without.values.at("sr")[a];
  const auto& sb = with.values.at("sr")[b];
  for (std::size_t e = 0; e < sa.size(); ++e) {
    if (sb[e] > sa[e]) wins.push_back(e);
    if (sb[e] < sa[e]) losses.push_back(e);
  }
  std::vector<std::size_t> out;
  for (std::size_t k = 0;
       static_cast<int>(out.size()) < count && (k < wins.size() || k < losses.size()); ++k) {
    if (k < wins.size()) out.push_back(wins[k]);
    if (k < losses.size() && static_cast<int>(out.size()) < count) out.push_back(losses[k]);
  }
  return out;
}

struct EpisodePair {
  std::string instr_id, without_png, with_png;
};

std::vector<EpisodePair> draw_episode_pairs(const Study& study, const Section& greedy,
                                            const std::string& dir, const ReportOptions& options) {
  std::vector<EpisodePair> out;
  const auto& plan = study.plan();
  const std::string split = plan.report_splits.back();
  if (!greedy.data.count(split)) return out;
  const auto& arms = greedy.data.at(split);
  const data::Dataset dataset(plan.world);
  const graph::NavGraphSet graphs(dataset.connectivity_dir());
  std::map<std::string, data::Episode> episodes;
  for (auto& e : dataset.load_episodes(split)) episodes.emplace(e.instr_id, e);
  for (std::size_t i = 0; i < plan.comparisons.size(); ++i) {
    const auto& c = plan.comparisons[i];
    auto a = arms.find(c.without), b = arms.find(c.with);
    if (a == arms.end() || b == arms.end() || a->second.instructions) continue;
    auto seed_b = std::find(b->second.seeds.begin(), b->second.seeds.end(), a->second.seeds[0]);
    if (seed_b == b->second.seeds.end()) continue;
    const std::int64_t seed = a->second.seeds[0];
    const auto picks = contrasting_episodes(
        a->second, 0, b->second, static_cast<std::size_t>(seed_b - b->second.seeds.begin()),
        options.episodes_drawn);
    for (auto e : picks) {
      const auto& id = a->second.instr_ids[e];
      const auto& episode = episodes.at(id);
      EpisodePair pair{id, "", ""};
      for (const auto* arm : {&c.without, &c.with}) {
        const auto results =
            eval::read_results(study.run_dir(*arm, seed) + "/results_" + split + ".json");
        auto r = std::find_if(results.begin(), results.end(),
                              [&](const eval::AgentResult& x) { return x.instr_id == id; });
        if (r == results.end()) continue;
        const auto png = dir + "/episode_" + std::to_string(i) + "_" + id + "_" + *arm + ".png";
        viz::write_trajectory_png(
            png, graphs.scan(episode.scan), episode, r->trajectory,
            {*arm + ", seed " + std::to_string(seed) + ", " + split + " " + id,
             episode.instruction});
        (arm == &c.without ? pair.without_png : pair.with_png) = png;
      }
      if (!pair.without_png.empty() && !pair.with_png.empty()) out.push_back(pair);
    }
  }
  return out;
}

// ---- Provenance and progress -------------------------------------------------------------------

json provenance(const Study& study) {
  std::set<std::string> commits, cpus, blas;
  for (const auto& cell : study.cells()) {
    if (cell.kind != CellKind::kTrain) continue;
    const auto run_json = study.run_dir(cell.arm, cell.seed) + "/run.json";
    if (!io::exists(run_json)) continue;
    const auto run = io::read_json(run_json);
    commits.insert(run.value("git_revision", "unknown"));
    const auto build = run.value("build", json::object());
    cpus.insert(build.value("torch_cpu_capability", "unknown"));
    blas.insert(build.value("blas", json::object()).value("core", "unknown"));
  }
  std::string world = "not recorded yet";
  for (const auto& cell : study.cells())
    if (cell.kind == CellKind::kTrain && io::exists(study.record_path(cell))) {
      world = io::read_json(study.record_path(cell)).value("world", world);
      break;
    }
  return {{"commits", commits},
          {"world_fingerprint", world},
          {"cpu_capability", cpus},
          {"blas_core", blas}};
}

std::vector<std::string> pending_cells(const Study& study, const Environment& env) {
  std::vector<std::string> out;
  for (const auto& cell : study.cells()) {
    const auto s = study.status(cell, env);
    if (s.state != CellStatus::kDone) out.push_back(cell.id + " (" + s.why + ")");
  }
  return out;
}

// ---- The documents -----------------------------------------------------------------------------

constexpr const char* kStyle =
    "body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}"
    "table{border-collapse:collapse;margin:.5em 0 1em}td,th{border:1px solid #ccc;padding:"
    ".25em .6em;text-align:right}td:first-child,th:first-child{text-align:left}"
    "th{background:#f3f3f3}.note{color:#555;font-size:.9em}pre{background:#f7f7f7;padding:1em;"
    "overflow-x:auto;font-size:.85em}img{max-width:100%}.pair{display:flex;gap:1em}"
    ".pair figure{flex:1;margin:0}figcaption{font-size:.85em;color:#555}";

// Says on the console when a picture did not decode (tests read the console in Chromium).
constexpr const char* kImageCheck =
    "<script>window.addEventListener('load',function(){for(const i of document.images)"
    "if(!i.complete||i.naturalWidth===0)console.error('picture failed: '+i.alt);});</script>\n";

std::string img(const std::string& path, const std::string& caption) {
  return "<figure><img alt=\"" + html_escape(caption) + "\" src=\"data:image/png;base64," +
         png_base64(path) + "\"><figcaption>" + html_escape(caption) + "</figcaption></figure>\n";
}

// Section headings with anchors, collected for the table of contents.
class Headings {
 public:
  std::string h2(const std::string& title) {
    const std::string id = "s" + std::to_string(entries_.size() + 1);
    entries_.push_back({id, title});
    return "<h2 id=\"" + id + "\">" + html_escape(title) + "</h2>\n";
  }
  std::string contents() const {
    std::string out = "<nav><ul>";
    for (const auto& [id, title] : entries_)
      out += "<li><a href=\"#" + id + "\">" + html_escape(title) + "</a></li>";
    return out + "</ul></nav>\n";
  }

 private:
  std::vector<std::pair<std::string, std::string>> entries_;
};

std::string read_protocol(const Plan& plan) {
  if (plan.protocol.empty()) return "";
  if (!io::exists(plan.protocol))
    throw DataError(plan.source, "", "protocol", plan.protocol + " does not exist");
  return io::read_file(plan.protocol);
}

// The report being written: Markdown tables, the HTML body and every number.
class ReportWriter {
 public:
  ReportWriter(const Study& study, const ReportOptions& options)
      : study_(study), plan_(study.plan()), options_(options), dir_(study.dir() + "/report") {
    fs::create_directories(dir_);
  }

  std::string write() {
    const auto sections = load_sections(study_);
    const auto pending = pending_cells(study_, current_environment(plan_));
    const std::string summary = summary_line(pending.size());
    md_ << "# Study " << plan_.name << "\n\n" << summary << "\n\n";
    for (const auto& section : sections) add_section(section);
    add_training();
    if (!sections.empty()) add_episode_pairs(sections.front());
    add_pending(pending);
    body_ << headings_.h2("Plan") << "<pre>" << html_escape(plan_.text) << "</pre>\n";
    const std::string protocol = read_protocol(plan_);
    if (!protocol.empty())
      body_ << headings_.h2("Protocol") << "<pre>" << html_escape(protocol) << "</pre>\n";
    const std::string index = dir_ + "/index.html";
    io::write_file_atomic(index,
                          "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
                          "<title>Study " +
                              html_escape(plan_.name) + "</title><style>" + kStyle +
                              "</style></head><body>\n<h1>Study " + html_escape(plan_.name) +
                              "</h1>\n<p>" + html_escape(summary) + "</p>\n" +
                              headings_.contents() + body_.str() + kImageCheck +
                              "</body></html>\n");
    io::write_file_atomic(dir_ + "/tables.md", md_.str());
    write_summary_json(pending);
    return index;
  }

 private:
  std::string summary_line(std::size_t pending) {
    origin_ = provenance(study_);
    std::ostringstream out;
    out << "Commit(s) " << origin_["commits"].dump() << ", world "
        << origin_["world_fingerprint"].get<std::string>() << ", CPU "
        << origin_["cpu_capability"].dump() << ", BLAS " << origin_["blas_core"].dump() << "; "
        << study_.cells().size() - pending << " of " << study_.cells().size() << " cells done.";
    return out.str();
  }

  void add_section(const Section& section) {
    if (section.data.empty()) return;
    body_ << headings_.h2(section.title);
    md_ << "## " << section.title << "\n\n";
    auto& section_numbers = numbers_[section.title];
    for (const auto& split : plan_.report_splits) {
      if (!section.data.count(split)) continue;
      for (bool instructions : {false, true}) {
        bool any = false;
        for (const auto& [name, data] : section.data.at(split))
          any = any || data.instructions == instructions;
        if (!any) continue;
        const Table t =
            split_table(study_, section, split, instructions, options_, section_numbers);
        md_ << markdown(t);
        body_ << html(t);
      }
    }
    const Picture dots = dot_plots(study_, section, dir_, options_);
    body_ << img(dots.path, dots.caption);
  }

  void add_training() {
    if (plan_.comparisons.empty()) return;
    body_ << headings_.h2("Training");
    for (const auto& p : training_curves(study_, dir_)) body_ << img(p.path, p.caption);
  }

  void add_episode_pairs(const Section& greedy) {
    const auto pairs = draw_episode_pairs(study_, greedy, dir_, options_);
    if (pairs.empty()) return;
    body_ << headings_.h2("The same episodes without and with") << "<p class=\"note\">"
          << html_escape(greedy.title + ", " + plan_.report_splits.back() +
                         ", the first seed both arms have: episodes where they differ in success")
          << "</p>\n";
    for (const auto& p : pairs)
      body_ << "<div class=\"pair\">" << img(p.without_png, p.instr_id + " without")
            << img(p.with_png, p.instr_id + " with") << "</div>\n";
  }

  void add_pending(const std::vector<std::string>& pending) {
    if (pending.empty()) return;
    body_ << headings_.h2("Not done yet") << "<ul>";
    md_ << "## Not done yet\n\n";
    for (const auto& p : pending) {
      body_ << "<li>" << html_escape(p) << "</li>";
      md_ << "- " << p << "\n";
    }
    body_ << "</ul>\n";
    md_ << "\n";
  }

  void write_summary_json(const std::vector<std::string>& pending) {
    const json summary = {{"plan", plan_.name},
                          {"provenance", origin_},
                          {"pending", pending},
                          {"bootstrap",
                           {{"resamples", options_.bootstrap.resamples},
                            {"level", options_.bootstrap.level},
                            {"seed", options_.bootstrap.seed}}},
                          {"numbers", numbers_}};
    io::write_file_atomic(dir_ + "/summary.json", summary.dump(2) + "\n");
  }

  const Study& study_;
  const Plan& plan_;
  const ReportOptions& options_;
  const std::string dir_;
  std::ostringstream md_, body_;
  Headings headings_;
  json numbers_ = json::object(), origin_;
};

}  // namespace

std::string write_report(const Study& study, const ReportOptions& options) {
  return ReportWriter(study, options).write();
}

}  // namespace vln::study
