// `grasprt inspect FILE [--json] [--no-verify] [--max-elements N]`: prints the
// format version, metadata, tensors (dtype, shape, bytes, offset) and each
// tensor's checksum status. Exit 1 if any checksum mismatches.
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>

#include "tools/cli/args.hpp"
#include "tools/cli/command.hpp"
#include "weights/reader.hpp"

namespace grasprt::cli {
namespace {

using nlohmann::json;
using weights::MetaValue;

template <typename T>
std::string scalar_text(const T& x) {
  if constexpr (std::is_same_v<T, bool>) {
    return x ? "true" : "false";
  } else if constexpr (std::is_same_v<T, std::string>) {
    return json(x).dump(-1, ' ', false, json::error_handler_t::replace);
  } else if constexpr (std::is_floating_point_v<T>) {
    char b[32];
    std::snprintf(b, sizeof b, "%.9g", static_cast<double>(x));
    return b;
  } else if constexpr (std::is_signed_v<T>) {
    return std::to_string(static_cast<long long>(x));
  } else {
    return std::to_string(static_cast<unsigned long long>(x));
  }
}

std::string value_text(const MetaValue& v, size_t max_elements) {
  return std::visit(
      [&](const auto& x) -> std::string {
        using T = std::decay_t<decltype(x)>;
        if constexpr (requires { typename T::value_type; } && !std::is_same_v<T, std::string>) {
          std::string s = "[";
          for (size_t i = 0; i < x.size() && i < max_elements; ++i) {
            if (i) s += ", ";
            s += scalar_text(static_cast<typename T::value_type>(x[i]));
          }
          if (x.size() > max_elements) s += ", ... (" + std::to_string(x.size()) + " total)";
          return s + "]";
        } else {
          std::string s = scalar_text(x);
          if (s.size() > 200) s = s.substr(0, 200) + "... (" + std::to_string(s.size()) + " chars)";
          return s;
        }
      },
      v.storage());
}

template <typename T>
json scalar_json(const T& x) {
  if constexpr (std::is_floating_point_v<T>) {
    if (!std::isfinite(x)) return json(scalar_text(x));  // JSON has no NaN/Inf
  }
  return json(x);
}

json value_json(const MetaValue& v) {
  return std::visit(
      [&](const auto& x) -> json {
        using T = std::decay_t<decltype(x)>;
        if constexpr (requires { typename T::value_type; } && !std::is_same_v<T, std::string>) {
          json a = json::array();
          for (const auto& e : x) a.push_back(scalar_json(static_cast<typename T::value_type>(e)));
          return a;
        } else {
          return scalar_json(x);
        }
      },
      v.storage());
}

const char* crc_text(weights::CrcState s) {
  switch (s) {
    case weights::CrcState::kOk:
      return "ok";
    case weights::CrcState::kMismatch:
      return "MISMATCH";
    case weights::CrcState::kUnchecked:
      return "unchecked";
  }
  return "?";
}

}  // namespace

int cmd_inspect(int argc, char** argv) {
  auto args = Args::parse(argc, argv, {"max-elements"}, {"json", "no-verify", "help"});
  if (!args) return report_error("inspect", args.status());
  if (args->has("help") || args->positional().size() != 1) {
    std::fprintf(args->has("help") ? stdout : stderr,
                 "usage: grasprt inspect FILE.grw [--json] [--no-verify] [--max-elements N]\n");
    return args->has("help") ? 0 : 2;
  }
  auto max_el = args->get_int("max-elements", 8);
  if (!max_el) return report_error("inspect", max_el.status());
  const std::string& path = args->positional()[0];
  auto f = weights::WeightsFile::open(path, {weights::Verify::kOff});
  if (!f) return report_error("inspect", f.status());
  size_t bad = 0;
  uint64_t total = 0;
  for (size_t i = 0; i < f->tensors().size(); ++i) {
    total += f->tensors()[i].byte_length;
    if (!args->has("no-verify") && !f->verify_tensor(i)) ++bad;
  }
  const std::string version =
      std::to_string(weights::kMajorVersion) + "." + std::to_string(f->minor_version());
  if (args->has("json")) {
    json out;
    out["file"] = path;
    out["format_version"] = version;
    out["file_bytes"] = f->file_size();
    out["header_bytes"] = f->header_bytes();
    out["header_checksum"] = "ok";
    json meta = json::object();
    for (const auto& e : f->metadata().entries()) {
      meta[e.key] = {{"type", e.value.type_name()}, {"value", value_json(e.value)}};
    }
    out["metadata"] = meta;
    json ts = json::array();
    for (size_t i = 0; i < f->tensors().size(); ++i) {
      const auto& t = f->tensors()[i];
      json dims = json::array();
      for (int k = 0; k < t.shape.rank(); ++k) dims.push_back(t.shape[k]);
      ts.push_back({{"name", t.name},
                    {"dtype", weights::file_dtype_name(t.dtype)},
                    {"shape", dims},
                    {"offset", t.offset},
                    {"bytes", t.byte_length},
                    {"crc32c", t.crc32c},
                    {"checksum", crc_text(f->crc_state(i))}});
    }
    out["tensors"] = ts;
    out["tensor_bytes"] = total;
    out["checksum_mismatches"] = bad;
    std::printf("%s\n", out.dump(2, ' ', false, json::error_handler_t::replace).c_str());
    return bad ? 1 : 0;
  }
  std::printf("file: %s\nformat: grw %s, %llu bytes, header %llu bytes (checksum ok)\n",
              path.c_str(), version.c_str(), static_cast<unsigned long long>(f->file_size()),
              static_cast<unsigned long long>(f->header_bytes()));
  std::printf("metadata: %zu entries\n", f->metadata().size());
  for (const auto& e : f->metadata().entries()) {
    std::printf("  %-40s %-14s %s\n", e.key.c_str(), e.value.type_name().c_str(),
                value_text(e.value, static_cast<size_t>(*max_el)).c_str());
  }
  std::printf("tensors: %zu, %llu bytes\n", f->tensors().size(),
              static_cast<unsigned long long>(total));
  std::printf("  %-48s %-6s %-22s %12s %12s  %s\n", "name", "dtype", "shape", "bytes", "offset",
              "crc32c");
  for (size_t i = 0; i < f->tensors().size(); ++i) {
    const auto& t = f->tensors()[i];
    std::printf("  %-48s %-6s %-22s %12llu %12llu  %08X %s\n", t.name.c_str(),
                weights::file_dtype_name(t.dtype).c_str(), t.shape.to_string().c_str(),
                static_cast<unsigned long long>(t.byte_length),
                static_cast<unsigned long long>(t.offset), t.crc32c, crc_text(f->crc_state(i)));
  }
  if (args->has("no-verify")) {
    std::printf("checksums: tensors not verified (--no-verify)\n");
  } else if (bad) {
    std::printf("checksums: %zu of %zu tensors MISMATCH\n", bad, f->tensors().size());
  } else {
    std::printf("checksums: all %zu tensors ok\n", f->tensors().size());
  }
  return bad ? 1 : 0;
}

}  // namespace grasprt::cli
