// Pre-trained word vectors in GloVe's text format (one word per line followed by its d values,
// separated by single spaces; the same d on every line), as Speaker-Follower's follower and
// speaker use them (300-d GloVe, frozen; reference digest 2.4, 5.2, 5.3). Only the rows of a
// word vocabulary's words are kept, so a multi-gigabyte file costs one pass and little memory.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "vln/data/tokenizer.hpp"

namespace vln::data {

struct WordVectors {
  int dim = 0;
  /// vocab_size x dim, row = token id; rows of words the file lacks (and the specials) are 0.
  std::vector<float> values;
  std::vector<bool> found;  ///< per token id: the file had the word
  std::size_t found_count = 0;
};

/// The vectors of `vocabulary`'s words from the GloVe-format file `path`. DataError naming the
/// file and "line N" when a line has a value that is not a finite number or a different number of
/// values than the first line; naming the file when it is empty, cannot be read, or has none of
/// the vocabulary's words. A word listed twice keeps its first vector (GloVe files have none).
WordVectors read_word_vectors(const std::string& path, const WordTokenizer& vocabulary);

}  // namespace vln::data
