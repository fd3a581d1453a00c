#include "formats/movie_writer.h"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <optional>
#include <regex>
#include <sstream>
#include <vector>

#include "base/atomic_file.h"
#include "base/check.h"
#include "base/error.h"
#include "formats/png_image.h"

namespace kinvis {
namespace {

namespace fs = std::filesystem;

enum class MovieCodec { kH264, kVp9 };

std::string lowercase(std::string text) {
  for (char& c : text) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return text;
}

void requireParentFolder(const fs::path& path) {
  const fs::path parent = path.parent_path();
  std::error_code error;
  if (!parent.empty() && !fs::is_directory(parent, error))
    throw OutputError("the folder to write into does not exist", parent.string(),
                      "create it first");
}

bool isExecutableFile(const fs::path& path) {
  struct stat info;
  return ::stat(path.c_str(), &info) == 0 && S_ISREG(info.st_mode) &&
         ::access(path.c_str(), X_OK) == 0;
}

// Resolves `program` as execvp would, but here, so a missing ffmpeg is reported when the sink
// opens (before a long render) rather than by a child that fails to start.
std::optional<fs::path> findProgram(const std::string& program) {
  if (program.find('/') != std::string::npos)
    return isExecutableFile(program) ? std::optional<fs::path>(program) : std::nullopt;
  const char* searchPath = std::getenv("PATH");
  std::stringstream folders(searchPath ? searchPath : "/usr/local/bin:/usr/bin:/bin");
  std::string folder;
  while (std::getline(folders, folder, ':')) {
    const fs::path candidate = fs::path(folder.empty() ? "." : folder) / program;
    if (isExecutableFile(candidate)) return candidate;
  }
  return std::nullopt;
}

std::string lastNonEmptyLine(const fs::path& file) {
  std::ifstream in(file);
  std::string line, last;
  while (std::getline(in, line)) {
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
    if (!line.empty()) last = line;
  }
  return last;
}

void checkFrameSize(const Image& frame, int width, int height) {
  KINVIS_CHECK(frame.width > 0 && frame.height > 0);
  KINVIS_CHECK_EQ(frame.rgba.size(), static_cast<std::size_t>(frame.width) *
                                         static_cast<std::size_t>(frame.height) * 4);
  if (width > 0) {
    KINVIS_CHECK_EQ(frame.width, width);
    KINVIS_CHECK_EQ(frame.height, height);
  }
}

// Encodes frames by piping raw RGBA into ffmpeg. The pipe is a socket pair so writes can pass
// MSG_NOSIGNAL: an ffmpeg that dies mid-movie then gives EPIPE, reported with its last words,
// instead of a SIGPIPE that would kill kinvis without a message.
class MovieSink final : public FrameSink {
 public:
  MovieSink(fs::path path, MovieCodec codec, const FrameSinkOptions& options)
      : path_(std::move(path)), output_(path_), codec_(codec), options_(options) {
    const std::optional<fs::path> ffmpeg = findProgram(options.ffmpeg);
    if (!ffmpeg) {
      const bool searched = options.ffmpeg.find('/') == std::string::npos;
      throw OutputError(searched
                            ? "cannot encode a movie: " + options.ffmpeg + " was not found on PATH"
                            : "cannot encode a movie: no ffmpeg program at " + options.ffmpeg,
                        path_.string(),
                        "install ffmpeg with apt-get install ffmpeg, or give a folder name to "
                        "write PNG frames instead");
    }
    ffmpegPath_ = *ffmpeg;
    // The movie must be creatable before a long render starts, not only once ffmpeg opens it.
    const int fd =
        ::open(output_.temporary().c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0)
      throw OutputError("cannot create: " + systemErrorText(errno), output_.temporary().string());
    ::close(fd);
  }

  ~MovieSink() override {
    if (childPid_ > 0) {
      // Abandoned (cancel or error): stop the encoder rather than let it finish a movie
      // nobody will keep.
      closeInput();
      ::kill(childPid_, SIGKILL);
      int status = 0;
      while (::waitpid(childPid_, &status, 0) < 0 && errno == EINTR) {
      }
    } else {
      closeInput();
    }
    std::error_code error;
    if (!logPath_.empty()) fs::remove(logPath_, error);
  }

  void write(const Image& frame) override {
    KINVIS_CHECK(!finished_);
    checkFrameSize(frame, width_, height_);
    // A dead encoder is not restarted halfway through a movie.
    if (failed_) throw OutputError("ffmpeg has already failed on this movie", path_.string());
    if (frames_ == 0) start(frame.width, frame.height);
    const std::uint8_t* bytes = frame.rgba.data();
    if (paddedWidth_ != width_ || paddedHeight_ != height_) {
      padFrame(frame);
      bytes = padded_.data();
    }
    sendAll(bytes,
            static_cast<std::size_t>(paddedWidth_) * static_cast<std::size_t>(paddedHeight_) * 4);
    ++frames_;
  }

  void finish() override {
    KINVIS_CHECK(!finished_);
    if (frames_ == 0) throw OutputError("no frames to encode", path_.string());
    if (failed_) throw OutputError("ffmpeg has already failed on this movie", path_.string());
    closeInput();
    const int status = reap();
    if (!(WIFEXITED(status) && WEXITSTATUS(status) == 0)) throw encoderFailure(status);
    output_.commit();
    finished_ = true;
  }

  std::size_t framesWritten() const override { return frames_; }
  const fs::path& path() const override { return path_; }

 private:
  std::vector<std::string> arguments() const {
    std::ostringstream size, rate;
    size << paddedWidth_ << 'x' << paddedHeight_;
    rate << options_.framesPerSecond;
    std::vector<std::string> args = {ffmpegPath_.string(),
                                     "-hide_banner",
                                     "-nostats",
                                     "-loglevel",
                                     "error",
                                     "-y",
                                     "-f",
                                     "rawvideo",
                                     "-pix_fmt",
                                     "rgba",
                                     "-video_size",
                                     size.str(),
                                     "-framerate",
                                     rate.str(),
                                     "-i",
                                     "pipe:0",
                                     "-an"};
    const std::vector<std::string> encoder =
        codec_ == MovieCodec::kH264
            ? std::vector<std::string>{"-c:v",       "libx264", "-preset",
                                       "medium",     "-crf",    std::to_string(options_.h264Crf),
                                       "-pix_fmt",   "yuv420p", "-movflags",
                                       "+faststart", "-f",      "mp4"}
            // -b:v 0 makes -crf constant quality for VP9 rather than a bitrate cap.
            : std::vector<std::string>{
                  "-c:v",     "libvpx-vp9", "-crf",    std::to_string(options_.vp9Crf),
                  "-b:v",     "0",          "-row-mt", "1",
                  "-pix_fmt", "yuv420p",    "-f",      "webm"};
    args.insert(args.end(), encoder.begin(), encoder.end());
    args.push_back(output_.temporary().string());
    return args;
  }

  void start(int width, int height) {
    width_ = width;
    height_ = height;
    // yuv420p stores chroma per 2x2 block, so libx264 refuses odd sizes.
    paddedWidth_ = width + (width & 1);
    paddedHeight_ = height + (height & 1);

    const fs::path tmp = fs::temp_directory_path();
    const std::string logName = (tmp / "kinvis-ffmpeg-XXXXXX.log").string();
    std::vector<char> logBuffer(logName.begin(), logName.end());
    logBuffer.push_back('\0');
    const int logFd = ::mkostemps(logBuffer.data(), 4, O_CLOEXEC);
    if (logFd < 0)
      throw OutputError("cannot create a log file for ffmpeg: " + systemErrorText(errno),
                        tmp.string());
    logPath_ = logBuffer.data();

    int sockets[2];
    if (::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, sockets) != 0) {
      const int error = errno;
      ::close(logFd);
      throw OutputError("cannot open a pipe to ffmpeg: " + systemErrorText(error), path_.string());
    }

    const std::vector<std::string> args = arguments();
    std::vector<char*> argv;
    for (const std::string& arg : args) argv.push_back(const_cast<char*>(arg.c_str()));
    argv.push_back(nullptr);

    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_adddup2(&actions, sockets[1], STDIN_FILENO);
    posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_adddup2(&actions, logFd, STDERR_FILENO);
    posix_spawnattr_t attributes;
    posix_spawnattr_init(&attributes);
    // Its own process group, so Ctrl-C reaches only kinvis: kinvis then cancels cleanly and
    // stops ffmpeg itself, rather than meeting an ffmpeg that died first and reporting that.
    posix_spawnattr_setflags(&attributes, POSIX_SPAWN_SETPGROUP);
    posix_spawnattr_setpgroup(&attributes, 0);
    pid_t pid = -1;
    const int spawnError =
        ::posix_spawn(&pid, ffmpegPath_.c_str(), &actions, &attributes, argv.data(), environ);
    posix_spawnattr_destroy(&attributes);
    posix_spawn_file_actions_destroy(&actions);
    ::close(sockets[1]);
    ::close(logFd);
    if (spawnError != 0) {
      ::close(sockets[0]);
      throw OutputError("cannot start " + ffmpegPath_.string() + ": " + systemErrorText(spawnError),
                        path_.string(), "install ffmpeg: apt-get install ffmpeg");
    }
    childPid_ = pid;
    inputFd_ = sockets[0];
  }

  // Repeats the last column and row: an edge-coloured border is invisible where black would
  // draw a line.
  void padFrame(const Image& frame) {
    const std::size_t outRow = static_cast<std::size_t>(paddedWidth_) * 4;
    const std::size_t inRow = static_cast<std::size_t>(width_) * 4;
    padded_.resize(outRow * static_cast<std::size_t>(paddedHeight_));
    for (int y = 0; y < paddedHeight_; ++y) {
      const std::size_t sourceRow = static_cast<std::size_t>(std::min(y, height_ - 1));
      const std::uint8_t* in = frame.rgba.data() + sourceRow * inRow;
      std::uint8_t* out = padded_.data() + static_cast<std::size_t>(y) * outRow;
      std::memcpy(out, in, inRow);
      if (paddedWidth_ != width_) std::memcpy(out + inRow, in + inRow - 4, 4);
    }
  }

  void sendAll(const std::uint8_t* data, std::size_t bytes) {
    while (bytes > 0) {
      const ssize_t sent = ::send(inputFd_, data, bytes, MSG_NOSIGNAL);
      if (sent < 0) {
        if (errno == EINTR) continue;
        const int error = errno;
        if (error == EPIPE || error == ECONNRESET) {
          closeInput();
          throw encoderFailure(reap());
        }
        throw OutputError("cannot send a frame to ffmpeg: " + systemErrorText(error),
                          path_.string());
      }
      data += sent;
      bytes -= static_cast<std::size_t>(sent);
    }
  }

  void closeInput() {
    if (inputFd_ >= 0) ::close(inputFd_);
    inputFd_ = -1;
  }

  int reap() {
    KINVIS_CHECK(childPid_ > 0);
    int status = 0;
    while (::waitpid(childPid_, &status, 0) < 0) {
      if (errno != EINTR) {
        status = -1;
        break;
      }
    }
    childPid_ = -1;
    return status;
  }

  OutputError encoderFailure(int status) {
    failed_ = true;
    std::string what = "ffmpeg failed";
    if (WIFEXITED(status))
      what += " (exit status " + std::to_string(WEXITSTATUS(status)) + ")";
    else if (WIFSIGNALED(status))
      what += std::string(" (killed by signal ") + std::to_string(WTERMSIG(status)) + ")";
    const std::string last = lastNonEmptyLine(logPath_);
    if (!last.empty()) what += ": " + last;
    return OutputError(what, path_.string());
  }

  fs::path path_;
  TemporaryOutput output_;  // the movie, written by ffmpeg under its temporary name
  fs::path ffmpegPath_, logPath_;
  MovieCodec codec_;
  FrameSinkOptions options_;
  pid_t childPid_ = -1;
  int inputFd_ = -1;
  int width_ = 0, height_ = 0, paddedWidth_ = 0, paddedHeight_ = 0;
  std::size_t frames_ = 0;
  bool finished_ = false;
  bool failed_ = false;  // ffmpeg exited with an error; the movie cannot be completed
  std::vector<std::uint8_t> padded_;
};

bool isFrameFileName(const std::string& name) {
  static const std::regex pattern("frame_[0-9]+\\.png");
  return std::regex_match(name, pattern);
}

// Writes numbered PNGs into the folder's temporary name (base/atomic_file.h) and renames the
// folder into place at the end; an existing folder of frames is emptied of them just before, so no
// stale frame of a longer earlier run survives among the new ones.
class FolderSink final : public FrameSink {
 public:
  FolderSink(fs::path path, bool overwrite) : path_(std::move(path)), output_(path_) {
    std::error_code error;
    if (fs::exists(path_, error)) {
      if (!fs::is_directory(path_, error))
        throw OutputError("exists and is not a folder", path_.string(),
                          "a frame folder needs a name without an extension, or .mp4/.webm");
      for (const fs::directory_entry& entry : fs::directory_iterator(path_)) {
        if (!overwrite)
          throw OutputError("the folder already holds files", path_.string(),
                            "pass {force} to replace its frames, or choose a new folder");
        if (!isFrameFileName(entry.path().filename().string()))
          throw OutputError("the folder holds files other than frame_*.png; not replacing it",
                            path_.string(), "choose a new folder");
      }
    }
    if (!fs::create_directory(output_.temporary(), error) || error)
      throw OutputError("cannot create folder: " + error.message(), output_.temporary().string());
  }

  void write(const Image& frame) override {
    checkFrameSize(frame, width_, height_);
    width_ = frame.width;
    height_ = frame.height;
    writePng(output_.temporary() / frameFileName(frames_), frame);
    ++frames_;
  }

  void finish() override {
    if (frames_ == 0) throw OutputError("no frames to write", path_.string());
    // The old frames are replaced only once the new ones are complete, and never a folder that
    // gained other files since the sink opened.
    std::error_code error;
    if (fs::is_directory(path_, error))
      for (const fs::directory_entry& entry : fs::directory_iterator(path_))
        if (!isFrameFileName(entry.path().filename().string()))
          throw OutputError("the folder gained files other than frame_*.png; not replacing it",
                            path_.string(), "the new frames are not kept: choose a new folder");
    output_.commitReplacingFolder();
  }

  std::size_t framesWritten() const override { return frames_; }
  const fs::path& path() const override { return path_; }

 private:
  fs::path path_;
  TemporaryOutput output_;
  int width_ = 0, height_ = 0;
  std::size_t frames_ = 0;
};

// One image: the last frame written, as a PNG file (`-o still.png`, usually with one frame).
class ImageSink final : public FrameSink {
 public:
  explicit ImageSink(fs::path path) : path_(std::move(path)) {
    // The file must be creatable before a long render starts.
    AtomicFile probe(path_);
  }

  void write(const Image& frame) override {
    checkFrameSize(frame, last_.width, last_.height);
    last_ = frame;
    ++frames_;
  }

  void finish() override {
    if (frames_ == 0) throw OutputError("no frame to write", path_.string());
    writePng(path_, last_);
  }

  std::size_t framesWritten() const override { return frames_; }
  const fs::path& path() const override { return path_; }

 private:
  fs::path path_;
  Image last_;
  std::size_t frames_ = 0;
};

}  // namespace

std::string frameFileName(std::size_t index) {
  char name[32];
  std::snprintf(name, sizeof name, "frame_%05zu.png", index);
  return name;
}

std::unique_ptr<FrameSink> openFrameSink(const fs::path& path, const FrameSinkOptions& options) {
  if (!(options.framesPerSecond > 0.0) || !std::isfinite(options.framesPerSecond))
    throw UsageError("frames per second must be a positive number, not " +
                     std::to_string(options.framesPerSecond));
  if (path.empty()) throw UsageError("no output name given");
  // "frames/" is the folder "frames".
  if (!path.has_filename() && path.has_parent_path() && path.parent_path() != path)
    return openFrameSink(path.parent_path(), options);
  requireParentFolder(path);
  std::error_code error;
  const std::string extension = lowercase(path.extension().string());
  if (extension.empty() || fs::is_directory(path, error))
    return std::make_unique<FolderSink>(path, options.overwrite);
  if (extension != ".mp4" && extension != ".webm" && extension != ".png")
    throw OutputError("unknown output extension \"" + path.extension().string() + "\"",
                      path.string(),
                      "use .mp4 or .webm for a movie, .png for one image (the last frame), or a "
                      "name without an extension for a folder of PNG frames");
  if (fs::exists(path, error)) {
    if (!options.overwrite)
      throw OutputError("the file already exists", path.string(), "pass {force} to replace it");
    if (fs::is_directory(path, error))
      throw OutputError("is a folder, not a movie file", path.string());
    // Issue 13: --force replaces an earlier output, never a device node or other special file.
    if (!fs::is_regular_file(path, error))
      throw OutputError("is not a regular file; {force} replaces only an earlier output",
                        path.string(), "choose another name");
  }
  if (extension == ".png") return std::make_unique<ImageSink>(path);
  return std::make_unique<MovieSink>(
      path, extension == ".mp4" ? MovieCodec::kH264 : MovieCodec::kVp9, options);
}

std::unique_ptr<FrameSink> openFrameSink(const fs::path& path, double framesPerSecond,
                                         bool overwrite) {
  FrameSinkOptions options;
  options.framesPerSecond = framesPerSecond;
  options.overwrite = overwrite;
  return openFrameSink(path, options);
}

}  // namespace kinvis
