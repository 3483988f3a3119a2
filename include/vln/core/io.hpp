// File helpers with errors that name the file.
#pragma once

#include <cstdint>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <string_view>
#include <vector>

namespace vln::io {

/// Whole file as bytes; throws vln::DataError("cannot open") naming the path.
std::string read_file(const std::string& path);
/// A file's bytes for parsing, mapped read-only with MAP_POPULATE: one system call instead of a
/// page fault per 4 KiB of a copied buffer (most of the time of reading a few MB on a VM). A file
/// that is not mapped (empty, not a regular file, or mmap refused) is read with read_file.
/// Errors as read_file.
class FileBytes {
 public:
  explicit FileBytes(const std::string& path);
  ~FileBytes();
  FileBytes(const FileBytes&) = delete;
  FileBytes& operator=(const FileBytes&) = delete;
  std::string_view view() const { return mapped_ ? std::string_view(mapped_, size_) : owned_; }

 private:
  const char* mapped_ = nullptr;
  std::size_t size_ = 0;
  std::string owned_;
};
/// A file written piece by piece and then put in place atomically: it is written to
/// "<target>.tmp.<pid>" and renamed over the target by commit(); destroyed without a commit (or
/// after a failed write or rename), the temporary file is removed and the target is untouched.
/// After a failure nothing more can be written, but fd() can still read what was. The target
/// and its checks are those of write_file_atomic below. Errors -> DataError naming `path`.
class AtomicFileWriter {
 public:
  explicit AtomicFileWriter(const std::string& path);
  ~AtomicFileWriter();
  AtomicFileWriter(const AtomicFileWriter&) = delete;
  AtomicFileWriter& operator=(const AtomicFileWriter&) = delete;
  void append(std::string_view bytes) { write_at(size_, bytes); }
  /// Overwrite or extend at `offset` (a header whose contents are known last).
  void write_at(std::uint64_t offset, std::string_view bytes);
  /// fsync when `durable`, then rename over the target. The descriptor stays open (for mapping
  /// what was written) until destruction.
  void commit(bool durable = true);
  std::uint64_t size() const { return size_; }
  int fd() const { return fd_; }

 private:
  [[noreturn]] void fail(const char* what, int err);

  std::string path_, target_, tmp_;
  int fd_ = -1;
  std::uint64_t size_ = 0;
  bool committed_ = false, failed_ = false;
};

/// Write atomically: to "<target>.tmp.<pid>", fsync, then rename over the target. The target is
/// `path` with symlinks followed (the link stays a link; an existing file keeps its mode); a
/// target that exists and is not a regular file (device, FIFO, directory) -> DataError naming
/// `path`, nothing written. Stale "<target>.tmp.<pid>" files of dead processes are removed
/// first. Creates no dirs.
void write_file_atomic(const std::string& path, std::string_view bytes);
/// The same for a file made of `parts` in order, written without joining them first (a
/// multi-GB feature cache is not copied into one string). `durable` false skips the fsync:
/// for files that are checksummed and rebuilt when damaged (caches), where a multi-GB fsync
/// would dominate the time.
void write_file_atomic(const std::string& path, const std::vector<std::string_view>& parts,
                       bool durable = true);
/// Parse JSON text; a syntax error -> DataError naming `source`, the line and the column; a number
/// beyond double range (1e999) -> DataError naming `source`, line, column and the key path as
/// field ("train.lr", "[12].heading"). Every nlohmann parse failure becomes a DataError.
nlohmann::json parse_json(std::string_view text, const std::string& source);
/// Parse a JSON file; errors as parse_json, naming the file.
nlohmann::json read_json(const std::string& path);
/// One id per line (scans.txt): blanks around ids, CRLF and empty lines are tolerated; a line
/// with two words -> DataError naming the file and line.
std::vector<std::string> read_id_list(const std::string& path);
/// Create a directory (and parents) or throw DataError naming it if impossible/unwritable.
void ensure_writable_dir(const std::string& dir);
bool exists(const std::string& path);

}  // namespace vln::io
