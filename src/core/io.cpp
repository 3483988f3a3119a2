#include "vln/core/io.hpp"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>
#include <unordered_map>
#include <utility>
#include <vector>

#include "vln/core/error.hpp"
#include "vln/core/json.hpp"

namespace vln::io {

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in)
    throw DataError(path, "", "", std::string("cannot open for reading: ") + std::strerror(errno));
  // One pre-sized read: no stream-to-stream copy.
  const std::streamoff size = in.tellg();
  std::string bytes(static_cast<std::size_t>(std::max<std::streamoff>(size, 0)), '\0');
  in.seekg(0);
  if (size > 0 && !in.read(bytes.data(), size)) throw DataError(path, "", "", "read failed");
  return bytes;
}

namespace {

/// The file a write to `path` must change: symlinks followed (also dangling ones, whose target
/// is created), so the link stays a link. More than 40 hops is a loop.
std::string resolve_write_target(const std::string& path) {
  std::filesystem::path target(path);
  std::error_code ec;
  for (int hops = 0; std::filesystem::is_symlink(target, ec); ++hops) {
    if (hops == 40) throw DataError(path, "", "", "too many levels of symbolic links");
    const std::filesystem::path link = std::filesystem::read_symlink(target, ec);
    if (ec) throw DataError(path, "", "", "cannot read symbolic link: " + ec.message());
    target = link.is_absolute() ? link : target.parent_path() / link;
  }
  return target.string();
}

bool process_alive(pid_t pid) {
  return pid > 0 && (::kill(pid, 0) == 0 || errno == EPERM);
}

// "<name>.tmp.<pid>" files whose process is gone (a killed writer's leftovers), found with one
// listing per directory and process (so writing many files into one directory does not list it
// again for each) and removed when <name> is written. Those of live processes stay.
class StaleTempFiles {
 public:
  void remove_for(const std::filesystem::path& target) {
    std::filesystem::path dir = target.parent_path();
    if (dir.empty()) dir = ".";
    std::lock_guard<std::mutex> lock(mutex_);
    auto [listed, fresh] = by_dir_.try_emplace(dir.string());
    if (fresh) listed->second = list(dir);
    auto found = listed->second.find(target.filename().string());
    if (found == listed->second.end()) return;
    for (const auto& [name, pid] : found->second) {
      std::error_code ignored;
      if (!process_alive(pid)) std::filesystem::remove(dir / name, ignored);
    }
    listed->second.erase(found);
  }

 private:
  using ByTarget = std::unordered_map<std::string, std::vector<std::pair<std::string, pid_t>>>;

  static ByTarget list(const std::filesystem::path& dir) {
    ByTarget out;
    std::error_code ec;
    for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
      const std::string name = entry.path().filename().string();
      const std::size_t at = name.rfind(".tmp.");
      if (at == std::string::npos || at == 0) continue;
      const std::string digits = name.substr(at + 5);
      if (digits.empty() || digits.size() > 9 ||
          digits.find_first_not_of("0123456789") != std::string::npos)
        continue;
      const auto pid = static_cast<pid_t>(std::stol(digits));
      std::error_code ignored;
      if (!process_alive(pid) && entry.is_regular_file(ignored))
        out[name.substr(0, at)].emplace_back(name, pid);
    }
    return out;
  }

  std::mutex mutex_;
  std::unordered_map<std::string, ByTarget> by_dir_;
};

void remove_stale_temp_files(const std::filesystem::path& target) {
  static StaleTempFiles stale;
  stale.remove_for(target);
}

}  // namespace

AtomicFileWriter::AtomicFileWriter(const std::string& path) : path_(path) {
  target_ = resolve_write_target(path);
  struct stat st {};
  const bool exists = ::stat(target_.c_str(), &st) == 0;
  // Renaming over a device, FIFO or directory would replace it (as root even /dev/full).
  if (exists && !S_ISREG(st.st_mode))
    throw DataError(path, "", "",
                    "exists and is not a regular file (a device, directory, FIFO or socket): "
                    "refusing to replace it");
  remove_stale_temp_files(target_);
  tmp_ = target_ + ".tmp." + std::to_string(::getpid());
  const mode_t mode = exists ? (st.st_mode & 07777) : 0644;
  fd_ = ::open(tmp_.c_str(), O_RDWR | O_CREAT | O_TRUNC | O_CLOEXEC, mode);
  if (fd_ < 0) throw DataError(path, "", "", std::string("cannot write: ") + std::strerror(errno));
  if (exists) ::fchmod(fd_, mode);  // the umask must not change an existing file's mode
}

AtomicFileWriter::~AtomicFileWriter() {
  if (fd_ >= 0) ::close(fd_);
  if (!committed_) ::unlink(tmp_.c_str());
}

void AtomicFileWriter::fail(const char* what, int err) {
  failed_ = true;  // the descriptor stays open: what was written can still be read back
  throw DataError(path_, "", "", std::string(what) + ": " + std::strerror(err));
}

void AtomicFileWriter::write_at(std::uint64_t offset, std::string_view bytes) {
  VLN_CHECK(!failed_ && !committed_, "AtomicFileWriter used after a failure or commit");
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n =
        ::pwrite(fd_, bytes.data() + done, bytes.size() - done, static_cast<off_t>(offset + done));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) fail("write failed", n < 0 ? errno : ENOSPC);
    done += static_cast<std::size_t>(n);
  }
  size_ = std::max(size_, offset + bytes.size());
}

void AtomicFileWriter::commit(bool durable) {
  VLN_CHECK(!failed_ && !committed_, "AtomicFileWriter used after a failure or commit");
  // EINVAL: a file system without fsync (nothing to flush there).
  if (durable && ::fsync(fd_) != 0 && errno != EINVAL) fail("fsync failed", errno);
  if (::rename(tmp_.c_str(), target_.c_str()) != 0) fail("rename failed", errno);
  committed_ = true;
}

void write_file_atomic(const std::string& path, std::string_view bytes) {
  write_file_atomic(path, std::vector<std::string_view>{bytes});
}

void write_file_atomic(const std::string& path, const std::vector<std::string_view>& parts,
                       bool durable) {
  AtomicFileWriter file(path);
  for (const std::string_view bytes : parts) file.append(bytes);
  file.commit(durable);
}

namespace {

/// "line L column C" of a 0-based byte offset.
std::string line_and_column(std::string_view text, std::size_t byte) {
  std::size_t line = 1, col = 1;
  for (std::size_t i = 0; i < byte && i < text.size(); ++i) {
    if (text[i] == '\n') {
      ++line;
      col = 1;
    } else {
      ++col;
    }
  }
  return "line " + std::to_string(line) + " column " + std::to_string(col);
}

// Where a parse stopped, as a key path ("train.lr", "[12].heading"): a SAX pass that only tracks
// the containers it is in. Run only after the fast DOM parse has failed.
class KeyPathTracker {
 public:
  bool null() { return value(); }
  bool boolean(bool /*v*/) { return value(); }
  bool number_integer(std::int64_t /*v*/) { return value(); }
  bool number_unsigned(std::uint64_t /*v*/) { return value(); }
  bool number_float(double /*v*/, const std::string& /*text*/) { return value(); }
  bool string(std::string& /*v*/) { return value(); }
  bool binary(nlohmann::json::binary_t& /*v*/) { return value(); }
  bool start_object(std::size_t /*n*/) { return open(false); }
  bool start_array(std::size_t /*n*/) { return open(true); }
  bool end_object() { return close(); }
  bool end_array() { return close(); }
  bool key(std::string& name) {
    frames_.back().key = name;
    return true;
  }
  bool parse_error(std::size_t byte, const std::string& token,
                   const nlohmann::json::exception& /*error*/) {
    error_byte_ = byte;
    token_ = token;
    path_ = render();
    return false;
  }

  std::size_t error_byte() const { return error_byte_; }  ///< 1-based end of the bad token
  const std::string& token() const { return token_; }
  const std::string& path() const { return path_; }

 private:
  struct Frame {
    bool array = false;
    std::size_t index = 0;
    std::string key;
  };
  bool value() {
    if (!frames_.empty() && frames_.back().array) ++frames_.back().index;
    return true;
  }
  bool open(bool array) {
    frames_.push_back(Frame{array, 0, ""});
    return true;
  }
  bool close() {
    frames_.pop_back();
    return value();
  }
  std::string render() const {
    std::string out;
    for (const Frame& f : frames_) {
      if (f.array) {
        out += "[" + std::to_string(f.index) + "]";
      } else if (!f.key.empty()) {
        out += (out.empty() ? "" : ".") + f.key;
      }
    }
    return out;
  }

  std::vector<Frame> frames_;
  std::size_t error_byte_ = 0;
  std::string token_, path_;
};

}  // namespace

nlohmann::json parse_json(std::string_view text, const std::string& source) {
  try {
    return nlohmann::json::parse(text.begin(), text.end());
  } catch (const nlohmann::json::parse_error& e) {
    // e.byte is 1-based; derive line/column for a message people can act on.
    throw DataError(source, line_and_column(text, e.byte > 0 ? e.byte - 1 : 0), "",
                    "malformed JSON");
  } catch (const nlohmann::json::exception& e) {
    // A number beyond double range (1e999, out_of_range 406) or anything else the parser
    // refuses: name the key and the place, never an internal error.
    KeyPathTracker tracker;
    nlohmann::json::sax_parse(text.begin(), text.end(), &tracker);
    const std::size_t end = tracker.error_byte();
    const std::size_t start = end > tracker.token().size() ? end - tracker.token().size() : 0;
    std::string problem = e.id == 406 ? "number " + tracker.token() +
                                            " overflows (expected a finite number within double "
                                            "range)"
                                      : std::string("malformed JSON: ") + e.what();
    throw DataError(source, line_and_column(text, start), tracker.path(), problem);
  }
}

nlohmann::json read_json(const std::string& path) {
  const FileBytes bytes(path);
  return parse_json(bytes.view(), path);
}

FileBytes::FileBytes(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0)
    throw DataError(path, "", "", std::string("cannot open for reading: ") + std::strerror(errno));
  struct stat st {};
  if (::fstat(fd, &st) == 0 && S_ISREG(st.st_mode) && st.st_size > 0) {
    void* p = ::mmap(nullptr, static_cast<std::size_t>(st.st_size), PROT_READ,
                     MAP_PRIVATE | MAP_POPULATE, fd, 0);
    if (p != MAP_FAILED) {
      mapped_ = static_cast<const char*>(p);
      size_ = static_cast<std::size_t>(st.st_size);
    }
  }
  ::close(fd);
  if (!mapped_) owned_ = read_file(path);
}

FileBytes::~FileBytes() {
  if (mapped_) ::munmap(const_cast<char*>(mapped_), size_);
}

std::vector<std::string> read_id_list(const std::string& path) {
  std::istringstream in(read_file(path));
  std::vector<std::string> ids;
  std::string line;
  std::size_t line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    // Tolerate CRLF and surrounding blanks; skip empty lines.
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos) continue;
    const auto last = line.find_last_not_of(" \t\r");
    std::string id = line.substr(first, last - first + 1);
    if (id.find_first_of(" \t") != std::string::npos)
      throw DataError(path, "line " + std::to_string(line_no), "",
                      "expected one id per line, got '" + id + "'");
    ids.push_back(std::move(id));
  }
  return ids;
}

void ensure_writable_dir(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec || !std::filesystem::is_directory(dir))
    throw DataError(dir, "", "", "cannot create output directory: " + ec.message());
  if (::access(dir.c_str(), W_OK) != 0)
    throw DataError(dir, "", "", "output directory is not writable");
}

bool exists(const std::string& path) {
  return std::filesystem::exists(path);
}

}  // namespace vln::io

namespace vln::json {
const char* type_name(const nlohmann::json& v) {
  if (v.is_null()) return "null";
  if (v.is_boolean()) return "a boolean";
  if (v.is_number_integer()) return "an integer";
  if (v.is_number()) return "a number";
  if (v.is_string()) return "a string";
  if (v.is_array()) return "an array";
  if (v.is_object()) return "an object";
  return "an unknown JSON type";
}
}  // namespace vln::json
