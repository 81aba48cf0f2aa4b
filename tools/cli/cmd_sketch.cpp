// `grasprt sketch`: object image -> object sketch (Canny + Gaussian +
// dilation, black lines on white) and its corner cells on the 16x16
// attention grid (the set H of the image attention loss).
#include <cstdio>
#include <nlohmann/json.hpp>

#include "engine/file_util.hpp"
#include "models/diffusion/object_sketch.hpp"
#include "models/diffusion/sample_object.hpp"
#include "tools/cli/args.hpp"
#include "tools/cli/command.hpp"

namespace grasprt::cli {
namespace {

constexpr const char* kHelp =
    "usage: grasprt sketch (IMAGE | --sample) --out SKETCH.png [options]\n"
    "  --sample              use the built-in sample mug instead of IMAGE\n"
    "  --size N              output side in pixels (256)\n"
    "  --canny-low X         Canny thresholds (50, 150)\n"
    "  --canny-high X\n"
    "  --blur K              Gaussian kernel side, odd (3; 1 = off)\n"
    "  --dilate K            dilation kernel side (3; 1 = off)\n"
    "  --max-corners N       corner points kept, strongest first (8)\n"
    "  --corners-out FILE    write {\"points\": [[x, y]...], \"cells\": [...]} as JSON\n"
    "Prints the unique corner cells (row-major on the 16x16 grid).\n";

Status run(const Args& a) {
  diffusion::SketchOptions so;
  diffusion::CornerOptions co;
  GRASPRT_ASSIGN_OR_RETURN(const int64_t size, a.get_int("size", so.size));
  GRASPRT_ASSIGN_OR_RETURN(so.canny_low, a.get_double("canny-low", so.canny_low));
  GRASPRT_ASSIGN_OR_RETURN(so.canny_high, a.get_double("canny-high", so.canny_high));
  GRASPRT_ASSIGN_OR_RETURN(const int64_t blur, a.get_int("blur", so.blur_kernel));
  GRASPRT_ASSIGN_OR_RETURN(const int64_t dilate, a.get_int("dilate", so.dilate_kernel));
  GRASPRT_ASSIGN_OR_RETURN(const int64_t corners, a.get_int("max-corners", co.max_corners));
  so.size = static_cast<int>(size);
  so.blur_kernel = static_cast<int>(blur);
  so.dilate_kernel = static_cast<int>(dilate);
  co.max_corners = static_cast<int>(corners);
  const auto out = a.get("out");
  if (!out) return make_error(ErrorCode::kInvalidArgument, "--out SKETCH.png is required");
  cv::Mat image;
  if (a.has("sample")) {
    image = diffusion::draw_sample_mug(256);
  } else {
    if (a.positional().size() != 1)
      return make_error(ErrorCode::kInvalidArgument, "give one IMAGE (or --sample)");
    GRASPRT_ASSIGN_OR_RETURN(image, diffusion::read_image(a.positional()[0]));
  }
  GRASPRT_ASSIGN_OR_RETURN(cv::Mat sketch, diffusion::extract_object_sketch(image, so));
  GRASPRT_ASSIGN_OR_RETURN(diffusion::SketchCorners c, diffusion::sketch_corners(sketch, co));
  GRASPRT_RETURN_IF_ERROR(diffusion::write_image(*out, sketch));
  if (auto path = a.get("corners-out")) {
    nlohmann::json j;
    j["points"] = nlohmann::json::array();
    for (const auto& p : c.points) j["points"].push_back({p.x, p.y});
    j["cells"] = c.unique_cells;
    const std::string text = j.dump(1);
    GRASPRT_RETURN_IF_ERROR(write_file_atomically(*path, text.data(), text.size()));
  }
  std::printf("sketch %dx%d -> %s\ncorner cells:", sketch.cols, sketch.rows, out->c_str());
  for (int cell : c.unique_cells) std::printf(" %d", cell);
  std::printf("\n");
  return Status::ok();
}

}  // namespace

int cmd_sketch(int argc, char** argv) {
  auto a = Args::parse(
      argc, argv,
      {"out", "size", "canny-low", "canny-high", "blur", "dilate", "max-corners", "corners-out"},
      {"sample", "help"});
  if (!a.is_ok()) return report_error("sketch", a.status());
  if (a->has("help")) {
    std::printf("%s", kHelp);
    return 0;
  }
  const Status st = run(*a);
  return st.is_ok() ? 0 : report_error("sketch", st);
}

}  // namespace grasprt::cli
