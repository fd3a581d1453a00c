// Where rendered frames go: a movie encoded by the ffmpeg program (.mp4 with H.264, .webm with
// VP9) or a folder of numbered PNGs. Both write under a temporary name and move the result into
// place only when finish() succeeds, so a failed or cancelled render leaves nothing behind that
// looks complete. Progress reporting and cancel polling are the caller's (one call per frame).
#pragma once

#include <cstddef>
#include <filesystem>
#include <memory>
#include <string>

#include "formats/image.h"

namespace kinvis {

class FrameSink {
 public:
  virtual ~FrameSink() = default;
  // Appends one frame. Every frame must have the first frame's size. Throws OutputError when
  // the output cannot be written (for a movie: ffmpeg died; the message quotes its last line).
  virtual void write(const Image& frame) = 0;
  // Completes the output and moves it to its final name. Throws OutputError on failure, and
  // when no frame was written. A sink destroyed without finish() removes what it wrote, which
  // is how a cancel or an error on the caller's side discards a partial output.
  virtual void finish() = 0;
  virtual std::size_t framesWritten() const = 0;
  virtual const std::filesystem::path& path() const = 0;
};

struct FrameSinkOptions {
  double framesPerSecond = 30.0;
  bool overwrite = false;  // replace an existing output instead of refusing (--force)
  // The ffmpeg program: a name searched on PATH or a path. Checked when the sink opens, before
  // any frame is rendered.
  std::string ffmpeg = "ffmpeg";
  // Constant-quality settings: libx264 -crf (18 is visually lossless) and libvpx-vp9 -crf.
  int h264Crf = 18;
  int vp9Crf = 30;
};

// ".mp4" or ".webm" (any case) opens a movie; a path without an extension, or an existing
// folder, opens a frame folder of frame_00000.png, frame_00001.png, ...; any other extension is
// an OutputError. An existing output is an OutputError unless options.overwrite; a frame folder
// is only ever replaced when it holds nothing but frame_*.png files. Movies need even sizes for
// yuv420p: a frame with an odd width or height is padded by repeating its last column or row,
// so a 641x361 render becomes a 642x362 movie.
std::unique_ptr<FrameSink> openFrameSink(const std::filesystem::path& path,
                                         const FrameSinkOptions& options = {});
// The common case: default encoder settings and ffmpeg from PATH.
std::unique_ptr<FrameSink> openFrameSink(const std::filesystem::path& path, double framesPerSecond,
                                         bool overwrite);

// The name of frame `index` in a frame folder.
std::string frameFileName(std::size_t index);

}  // namespace kinvis
