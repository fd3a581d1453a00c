// `kinvis view --script FILE`: a list of actions, one a line, run by the viewer through the same
// functions its panel, keys and mouse call. The tests drive the viewer with it, and users make
// reproducible demos. '#' starts a comment.
//
//   set KEY VALUE          a setting, as `render --KEY VALUE` (e.g. set flocking.enabled on)
//   budget N               the particle budget (output.particles)
//   orbit DEGREES [UP]     turn about the up axis (and UP degrees of elevation)
//   trackball DX DY        a left drag of DX, DY pixels
//   pan DX DY              a right drag of DX, DY pixels
//   zoom FACTOR [X Y]      nearer by FACTOR (> 1), towards pixel X, Y (default the centre)
//   view NAME              front, back, right, left, top, bottom (the keys 1-6)
//   fit                    frame the data (F); reset-camera: the camera the viewer opened with (R)
//   reset                  the particles seeded again with output.seed
//   pause, resume, step [N]
//   wait N                 let N frames pass (simulated unless paused)
//   pick X Y               what is under pixel X, Y (printed)
//   screenshot PATH [WxH]  a PNG of the picture, drawn offscreen at WxH (default the window's)
//   window-shot PATH       a PNG of the whole window, panel included
//   report PATH            the particles' and the cache's state, and the frame times since
//                          the start or reset-statistics, as JSON (tests, benchmarks)
//   record PATH FRAMES     the next FRAMES frames to a movie or a folder of PNG frames (as
//                          render's output), waiting for them
//   tf V:O [V:O ...]       a store's opacity points (value:opacity), as the editor's
//   colormap NAME          the transfer function's colours: viridis, cool-warm, grayscale
//   tf-file PATH           a transfer function file, as `render --tf` reads
//   save-preset PATH       every setting, the transfer function and the camera, as
//                          `render --preset` reads
//   load-preset PATH
//   quit
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "formats/transfer_function.h"

namespace kinvis {

struct ScriptAction {
  enum Kind {
    kSet,
    kBudget,
    kOrbit,
    kTrackball,
    kPan,
    kZoom,
    kView,
    kFit,
    kResetCamera,
    kReset,
    kPause,
    kResume,
    kStep,
    kWait,
    kPick,
    kScreenshot,
    kWindowShot,
    kReport,
    kResetStatistics,
    kRecord,
    kTransfer,
    kColormap,
    kTransferFile,
    kSavePreset,
    kLoadPreset,
    kQuit
  };
  Kind kind = kQuit;
  std::vector<std::string> words;                       // the arguments as written
  std::vector<float> numbers;                           // the numeric arguments, checked
  std::vector<TransferFunction::OpacityPoint> opacity;  // tf's points, checked
  int width = 0, height = 0;                            // screenshot WxH; 0: the window's
  int line = 0;                                         // in the file, for messages
};

// The actions of a script; an InputError naming `where` and the line for anything it cannot
// read (an unknown action, a missing or non-numeric argument).
std::vector<ScriptAction> parseViewerScript(std::string_view text, std::string_view where);
// The file's actions; InputError when it cannot be read.
std::vector<ScriptAction> readViewerScript(const std::string& path);

}  // namespace kinvis
