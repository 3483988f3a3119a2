// The feature cache's local freshness stamp, "<tsv>.cache.stamp": which TSV file (device, inode,
// size, mtime, ctime) and which cache file (size, mtime) were last seen to match by content
// hash. While both files still stat the same, loading the cache skips re-hashing the TSV (4 GB at
// the official size, most of a cached load). Every write to the TSV changes its ctime, which no
// tool can set back, so an edit is always seen; a TSV changed within the clock's resolution of
// the stamp being written could be missed (git's "racy" case), so no stamp is written for a TSV
// whose time stamps are that recent. The stamp is local to this file system: a copied dataset
// re-hashes once and stamps again. The cache itself stays path- and time-independent.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

namespace vln::data::cache_stamp {

/// What stat says of a file: the stamp compares these.
struct FileId {
  std::uint64_t device, inode, size;
  std::int64_t mtime_ns, ctime_ns;
  bool operator==(const FileId& o) const {
    return device == o.device && inode == o.inode && size == o.size && mtime_ns == o.mtime_ns &&
           ctime_ns == o.ctime_ns;
  }
};

/// The file's identity now; nullopt if it cannot be stat()ed.
std::optional<FileId> identify(const std::string& path);

/// "<cache>.stamp"
std::string stamp_path(const std::string& cache);

/// True when the stamp names this TSV and this cache as they are now and the content hash the
/// cache was keyed by; false when anything differs or the stamp is missing or unreadable.
bool matches(const std::string& tsv, const std::string& cache, std::uint64_t tsv_hash);

/// Record that `tsv` (whose content hash is `tsv_hash`, computed from the bytes read while the
/// TSV was `tsv_before`) matches `cache`. Skipped, returning false, when the TSV changed since
/// `tsv_before` or within kRacySeconds of now, or the stamp cannot be written (the next load then
/// re-hashes, which is always correct).
bool write(const std::string& tsv, const FileId& tsv_before, const std::string& cache,
           std::uint64_t tsv_hash);

/// How recent a TSV modification may be for a stamp to be written.
constexpr double kRacySeconds = 2.0;

}  // namespace vln::data::cache_stamp
