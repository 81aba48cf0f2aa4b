#include "models/diffusion/dump_sink.hpp"

#include <algorithm>
#include <numeric>

namespace grasprt::diffusion {

DumpSink::DumpSink(const std::vector<std::string>& wanted)
    : wanted_(wanted.begin(), wanted.end()) {}

DumpSink DumpSink::listing() {
  DumpSink s;
  s.listing_ = true;
  return s;
}

bool DumpSink::wants(std::string_view name) const {
  return !listing_ && wanted_.find(name) != wanted_.end();
}

void DumpSink::note(std::string_view name) {
  if (offered_set_.insert(std::string(name)).second) offered_.emplace_back(name);
}

Status DumpSink::offer(std::string_view name, const Tensor& value) {
  note(name);
  if (!wants(name)) return Status::ok();
  GRASPRT_ASSIGN_OR_RETURN(Tensor copy, value.clone());
  auto it = kept_.find(name);
  if (it != kept_.end()) {
    it->second = std::move(copy);
  } else {
    kept_.emplace(std::string(name), std::move(copy));
  }
  return Status::ok();
}

std::vector<std::string> DumpSink::missing() const {
  std::vector<std::string> m;
  for (const auto& w : wanted_)
    if (kept_.find(w) == kept_.end()) m.push_back(w);
  return m;
}

namespace {
size_t edit_distance(std::string_view a, std::string_view b) {
  std::vector<size_t> row(b.size() + 1);
  std::iota(row.begin(), row.end(), size_t{0});
  for (size_t i = 1; i <= a.size(); ++i) {
    size_t diag = row[0];
    row[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      const size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diag = up;
    }
  }
  return row[b.size()];
}
}  // namespace

std::vector<std::string> nearest_names(std::string_view name, const std::vector<std::string>& valid,
                                       size_t count) {
  std::vector<std::pair<size_t, size_t>> d;  // (distance, index)
  d.reserve(valid.size());
  for (size_t i = 0; i < valid.size(); ++i) d.emplace_back(edit_distance(name, valid[i]), i);
  std::stable_sort(d.begin(), d.end(),
                   [](const auto& x, const auto& y) { return x.first < y.first; });
  std::vector<std::string> out;
  for (size_t i = 0; i < d.size() && i < count; ++i) out.push_back(valid[d[i].second]);
  return out;
}

Status check_dump_names(const std::vector<std::string>& wanted,
                        const std::vector<std::string>& valid) {
  const std::set<std::string_view> ok(valid.begin(), valid.end());
  for (const auto& w : wanted) {
    if (ok.count(w) != 0) continue;
    std::string near;
    for (const auto& n : nearest_names(w, valid)) near += (near.empty() ? "" : ", ") + n;
    return make_error(ErrorCode::kNotFound, "unknown dump name '" + w + "' (nearest: " + near +
                                                "; --list-dumps prints them all)");
  }
  return Status::ok();
}

}  // namespace grasprt::diffusion
