#include "weights/converter.hpp"

#include <fstream>
#include <memory>
#include <sstream>

#include "engine/tensor.hpp"
#include "weights/config_json.hpp"
#include "weights/mapped_file.hpp"
#include "weights/name_maps/name_map.hpp"
#include "weights/safetensors.hpp"
#include "weights/writer.hpp"

namespace grasprt::weights {
namespace {

bool is_float(FileDType t) {
  return t == FileDType::kF32 || t == FileDType::kF16 || t == FileDType::kBF16 ||
         t == FileDType::kF64;
}

Result<std::string> read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return make_error(ErrorCode::kNotFound, "cannot open '" + path + "'");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string with_prefix(const std::string& prefix, const std::string& name) {
  return prefix.empty() ? name : prefix + "." + name;
}

}  // namespace

Result<ConvertSummary> convert_safetensors(const ConvertOptions& options) {
  if (options.inputs.empty()) return make_error(ErrorCode::kInvalidArgument, "no input files");
  if (options.output.empty()) return make_error(ErrorCode::kInvalidArgument, "no output file (-o)");
  if (options.dtype && !is_float(*options.dtype)) {
    return make_error(ErrorCode::kInvalidArgument, "--dtype must be f32, f16 or bf16");
  }
  std::vector<NameTable> maps;
  for (const auto& m : options.maps) {
    GRASPRT_ASSIGN_OR_RETURN(NameTable table, make_name_table(m));
    maps.push_back(std::move(table));
  }
  Writer w;
  ConvertSummary sum;
  Metadata meta;
  meta.set("source.converter", std::string("grasprt convert"));
  for (const ConvertSource& cfg : options.configs) {
    GRASPRT_ASSIGN_OR_RETURN(std::string text, read_text(cfg.path));
    GRASPRT_RETURN_IF_ERROR(
        embed_json_config(text, with_prefix(cfg.prefix, "config."), &meta, cfg.path));
  }
  for (const ConvertSource& in : options.inputs) {
    GRASPRT_ASSIGN_OR_RETURN(std::shared_ptr<const MappedFile> file,
                             MappedFile::open(in.path, false));
    GRASPRT_ASSIGN_OR_RETURN(SafetensorsHeader h,
                             parse_safetensors(file->data(), file->size(), in.path));
    for (const auto& [k, v] : h.metadata) meta.set(with_prefix(in.prefix, "safetensors." + k), v);
    for (const SafetensorsTensor& t : h.tensors) {
      MappedName mapped{t.name};
      for (const NameTable& m : maps) {
        MappedName step = apply_name_table(m, mapped.name);
        mapped.changed = mapped.changed || step.changed;
        mapped.squeeze_1x1 = mapped.squeeze_1x1 || step.squeeze_1x1;
        mapped.name = std::move(step.name);
      }
      sum.renamed += mapped.changed ? 1 : 0;
      const std::string name = with_prefix(in.prefix, mapped.name);
      Shape shape = t.shape;
      if (mapped.squeeze_1x1 && shape.rank() == 4 && shape[2] == 1 && shape[3] == 1) {
        shape = Shape{shape[0], shape[1]};
      }
      const std::byte* bytes = file->data() + t.offset;
      Status st;
      if (options.dtype && is_float(t.dtype) && t.dtype != *options.dtype) {
        const Tensor src =
            Tensor::borrow(static_cast<const void*>(bytes), shape, *to_engine_dtype(t.dtype));
        GRASPRT_ASSIGN_OR_RETURN(Tensor converted, src.to(*to_engine_dtype(*options.dtype)));
        st = w.add_tensor(name, converted);
        ++sum.converted;
      } else {
        st = w.add_tensor(name, t.dtype, shape, bytes, t.byte_length, file);
      }
      if (!st) return st.with_context("'" + in.path + "': ");
      ++sum.tensors;
      sum.tensor_bytes += t.byte_length;
    }
  }
  for (const auto& e : meta.entries()) w.set_metadata(e.key, e.value);
  sum.metadata = meta.size();
  GRASPRT_RETURN_IF_ERROR(w.write(options.output));
  return sum;
}

}  // namespace grasprt::weights
