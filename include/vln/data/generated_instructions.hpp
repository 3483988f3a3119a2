// Generated-instructions files: what a speaker writes, in the reference's format (Speaker-
// Follower's speaker results, scored by its eval_speaker.py): a JSON object
//   {"<instr_id>": {"words": ["walk", "past", ...]}, ...}
// with instr_id "<path_id>_<k>" of a split. A speaker gives one instruction per path; the file
// may list it under one or under every instr_id of the path (all with the same words). The same
// instructions can be written in R2R format (one instruction per path, the words joined by
// spaces), so a person can read them and an augmentation dataset can be trained on.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "vln/data/episode.hpp"

namespace vln::data {

struct GeneratedInstruction {
  std::string instr_id;            ///< "<path_id>_<k>"
  std::vector<std::string> words;  ///< tokens as generated (not re-tokenized)
};
using GeneratedInstructions = std::vector<GeneratedInstruction>;

/// Parse a generated-instructions file's text; `source` names it in errors. Malformed JSON,
/// a top level that is not an object, an entry that is not an object, a missing "words", a
/// "words" that is not a list or holds a non-string -> DataError naming the instr_id (record)
/// and the field (e.g. "words[3]"). Other keys of an entry (e.g. "score") are ignored. Entries
/// come back sorted by instr_id (string order).
GeneratedInstructions parse_generated_instructions(std::string_view text,
                                                   const std::string& source);
GeneratedInstructions read_generated_instructions(const std::string& path);

/// Serialise as Python's json.dump(results) does (one line, ", " and ": " separators, ASCII
/// escapes), entries in the given order. Duplicate instr_ids -> vln::InternalError.
std::string write_generated_instructions(const GeneratedInstructions& generated);
/// write_generated_instructions into `path`, atomically.
void save_generated_instructions(const std::string& path, const GeneratedInstructions& generated);

/// A path of a split as the checks below see it: its id and how many instructions it has (0 for
/// an augmentation path, which has none yet; its one instr_id is then "<path_id>_0").
struct SplitPath {
  std::int64_t path_id = 0;
  int instructions = 0;
};
/// The split's paths in order of first appearance (episodes: grouped by path_id).
std::vector<SplitPath> split_paths(const std::vector<Episode>& episodes);
std::vector<SplitPath> split_paths(const std::vector<R2RPath>& paths);

/// The one hypothesis of each path of `paths`, in that order. DataError naming `source` and the
/// instr_id when an instr_id is not "<path_id>_<k>", not an instr_id of the split (`split_name`,
/// e.g. its file: unknown path_id or k beyond the path's instructions), or has words different
/// from another instr_id of the same path; naming the path_id when a path has no entry.
std::vector<std::vector<std::string>> hypotheses_per_path(const GeneratedInstructions& generated,
                                                          const std::vector<SplitPath>& paths,
                                                          const std::string& source,
                                                          const std::string& split_name);

/// The split's paths with their generated instruction as the only instruction (words joined by
/// single spaces); path_id, scan, path, heading and distance copied. Checked as
/// hypotheses_per_path. Serialise with write_r2r.
std::vector<R2RPath> with_generated_instructions(const std::vector<R2RPath>& split,
                                                 const GeneratedInstructions& generated,
                                                 const std::string& source,
                                                 const std::string& split_name);
/// write_r2r(with_generated_instructions(...)) into `path`, atomically.
void save_generated_as_r2r(const std::string& path, const std::vector<R2RPath>& split,
                           const GeneratedInstructions& generated, const std::string& source,
                           const std::string& split_name);

}  // namespace vln::data
