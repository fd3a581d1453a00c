#include "formats/isolated_volume.h"

#include <algorithm>
#include <cstring>
#include <mutex>
#include <optional>
#include <string_view>
#include <thread>

#include "base/check.h"
#include "base/wire_bytes.h"

namespace kinvis {
namespace {

// An open answer is a volume's geometry and two short texts.
constexpr std::uint64_t kMaxInfoBytes = 1 << 20;

std::string encodeInfo(const VolumeInfo& info) {
  WireWriter out;
  out.put(info.dims).put(static_cast<std::int32_t>(info.type)).put(info.spacing).put(info.origin);
  return out.text(info.description).text(info.upAxis).take();
}

std::optional<VolumeInfo> decodeInfo(std::string_view bytes) {
  WireReader in(bytes);
  VolumeInfo info;
  info.dims = in.get<Index3>();
  const auto type = in.get<std::int32_t>();
  info.spacing = in.get<Vec3d>();
  info.origin = in.get<Vec3d>();
  info.description = in.text();
  info.upAxis = in.text();
  if (!in.done() || type < 0 || type > static_cast<std::int32_t>(ScalarType::kF64))
    return std::nullopt;
  info.type = static_cast<ScalarType>(type);
  // The geometry was checked in the child; checked again, a corrupted answer is an InputError.
  validateVolumeInfo(info, info.description);
  return info;
}

constexpr char kOpen = 'O', kRead = 'R';

class IsolatedVolume final : public VolumeSource {
 public:
  IsolatedVolume(std::unique_ptr<IsolatedWorker> worker, VolumeInfo info)
      : worker_(std::move(worker)), info_(std::move(info)) {}

  const VolumeInfo& info() const override { return info_; }
  bool threadSafe() const override { return true; }

  void read(Index3 begin, Index3 count, float* out) override {
    checkBoxInside(begin, count, info_.dims);
    if (count.volume() == 0) return;
    const std::string request = WireWriter().put(kRead).put(begin).put(count).take();
    const auto voxels = static_cast<std::uint64_t>(count.volume());
    const std::string answer = worker_->call(
        request, isolationDeadlineSeconds(voxels * sizeof(double)), voxels * sizeof(float));
    if (answer.size() != voxels * sizeof(float)) worker_->answerMakesNoSense();
    std::memcpy(out, answer.data(), answer.size());
  }

 private:
  std::unique_ptr<IsolatedWorker> worker_;
  VolumeInfo info_;
};

}  // namespace

std::unique_ptr<VolumeSource> openIsolatedVolume(
    IsolationSubject subject, std::uint64_t fileBytes,
    std::function<std::unique_ptr<VolumeSource>()> open) {
  if (!IsolatedWorker::enabled()) return open();
  // Only the child's copy of this ever holds a source. The child reads on one thread per
  // channel, so a source that allows it is read side by side, as it would be here.
  struct Opened {
    std::mutex mutex;
    std::shared_ptr<VolumeSource> source;
  };
  auto opened = std::make_shared<Opened>();
  auto serve = [opened, open = std::move(open)](std::string_view request) -> std::string {
    WireReader in(request);
    const char kind = in.get<char>();
    if (kind == kOpen) {
      std::shared_ptr<VolumeSource> source = open();
      std::lock_guard lock(opened->mutex);
      opened->source = source;
      return encodeInfo(source->info());
    }
    KINVIS_CHECK(kind == kRead);
    std::shared_ptr<VolumeSource> source;
    {
      std::lock_guard lock(opened->mutex);
      source = opened->source;
    }
    KINVIS_CHECK(source != nullptr);
    const auto begin = in.get<Index3>(), count = in.get<Index3>();
    std::string voxels(static_cast<std::size_t>(count.volume()) * sizeof(float), '\0');
    if (source->threadSafe()) {
      source->read(begin, count, reinterpret_cast<float*>(voxels.data()));
    } else {
      std::lock_guard lock(opened->mutex);
      source->read(begin, count, reinterpret_cast<float*>(voxels.data()));
    }
    return voxels;
  };
  // As many channels as the threads that preprocess reads with, up to 8.
  const int channels = static_cast<int>(std::clamp(std::thread::hardware_concurrency(), 1u, 8u));
  auto worker = std::make_unique<IsolatedWorker>(std::move(subject), std::move(serve), channels);
  const std::string answer = worker->call(WireWriter().put(kOpen).take(),
                                          isolationDeadlineSeconds(fileBytes), kMaxInfoBytes);
  std::optional<VolumeInfo> info = decodeInfo(answer);
  if (!info) worker->answerMakesNoSense();
  return std::make_unique<IsolatedVolume>(std::move(worker), std::move(*info));
}

}  // namespace kinvis
