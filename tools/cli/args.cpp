#include "tools/cli/args.hpp"

#include <cstdio>
#include <cstdlib>

namespace grasprt::cli {

Result<Args> Args::parse(int argc, char** argv, const std::set<std::string>& valued,
                         const std::set<std::string>& switches) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    std::string s = argv[i];
    if (s.size() < 3 || s.rfind("--", 0) != 0) {
      a.positional_.push_back(s);
      continue;
    }
    std::string name = s.substr(2), value;
    const size_t eq = name.find('=');
    const bool inline_value = eq != std::string::npos;
    if (inline_value) {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
    }
    if (switches.count(name)) {
      if (inline_value)
        return make_error(ErrorCode::kInvalidArgument, "flag --" + name + " takes no value");
      a.values_[name] = "1";
    } else if (valued.count(name)) {
      if (!inline_value) {
        if (i + 1 >= argc)
          return make_error(ErrorCode::kInvalidArgument, "flag --" + name + " needs a value");
        value = argv[++i];
      }
      a.values_[name] = value;
    } else {
      return make_error(ErrorCode::kInvalidArgument, "unknown flag --" + name);
    }
  }
  return a;
}

std::optional<std::string> Args::get(const std::string& name) const {
  auto it = values_.find(name);
  if (it == values_.end()) return std::nullopt;
  return it->second;
}

std::string Args::get_or(const std::string& name, const std::string& fallback) const {
  return get(name).value_or(fallback);
}

Result<int64_t> Args::get_int(const std::string& name, int64_t fallback) const {
  auto v = get(name);
  if (!v) return fallback;
  char* end = nullptr;
  const long long x = std::strtoll(v->c_str(), &end, 10);
  if (v->empty() || *end != '\0')
    return make_error(ErrorCode::kInvalidArgument,
                      "--" + name + " expects an integer, got '" + *v + "'");
  return static_cast<int64_t>(x);
}

Result<double> Args::get_double(const std::string& name, double fallback) const {
  auto v = get(name);
  if (!v) return fallback;
  char* end = nullptr;
  const double x = std::strtod(v->c_str(), &end);
  if (v->empty() || *end != '\0')
    return make_error(ErrorCode::kInvalidArgument,
                      "--" + name + " expects a number, got '" + *v + "'");
  return x;
}

int report_error(const char* command, const Status& status) {
  std::fprintf(stderr, "grasprt %s: %s\n", command, status.to_string().c_str());
  return status.code() == ErrorCode::kInvalidArgument ? 2 : 1;
}

}  // namespace grasprt::cli
