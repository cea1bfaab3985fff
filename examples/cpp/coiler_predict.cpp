// coiler_predict: load a coiler PIGNN TorchScript file in C++, read its metadata, run predict_with_jacobian on the
// inputs in a text file, print the outputs as one JSON object (last stdout line) and time forward and
// forward + Jacobian (median over --iterations calls, one intra-op thread).
//
//   coiler_predict MODEL.pt INPUTS.txt [--iterations 1000] [--warmup 100]
//
// INPUTS.txt (whitespace-separated, '#' starts a comment line):
//   coiler-predictor-inputs 1 CASES M1 N D NU      header: format name, version, number of cases, shapes
//   then per case: M1*N*D history values (C order: oldest state first, keypoint 0..N-1, axis), then NU control values.
// The shapes in the header must equal the model's (m+1, N, d, n_u) from its metadata.
// Exit codes: 0 done, 2 bad input (unreadable model, foreign file, inputs that do not fit); message on stderr, one line.
#include <ATen/Parallel.h>
#include <torch/csrc/jit/api/module.h>
#include <torch/script.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

namespace {

struct BadInput : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Top-level keys of a JSON object -> raw text of their values (nested values are skipped, not parsed).
std::map<std::string, std::string> top_level_json(const std::string& s) {
  std::map<std::string, std::string> out;
  size_t i = 0;
  auto ws = [&] { while (i < s.size() && isspace(static_cast<unsigned char>(s[i]))) ++i; };
  auto skip_string = [&] {  // at the opening quote
    for (++i; i < s.size() && s[i] != '"'; ++i) if (s[i] == '\\') ++i;
    ++i;
  };
  auto skip_value = [&] {
    ws();
    if (i < s.size() && s[i] == '"') { skip_string(); return; }
    int depth = 0;
    for (; i < s.size(); ++i) {
      char c = s[i];
      if (c == '"') { skip_string(); --i; continue; }
      if (c == '{' || c == '[') ++depth;
      else if (c == '}' || c == ']') { if (depth == 0) return; if (--depth == 0) { ++i; return; } }
      else if (c == ',' && depth == 0) return;
    }
  };
  ws();
  if (i >= s.size() || s[i] != '{') throw BadInput("metadata_json is not a JSON object");
  ++i;
  while (true) {
    ws();
    if (i >= s.size() || s[i] == '}') break;
    if (s[i] != '"') throw BadInput("metadata_json: expected a key");
    size_t k0 = i + 1;
    skip_string();
    std::string key = s.substr(k0, i - k0 - 1);
    ws();
    if (i >= s.size() || s[i] != ':') throw BadInput("metadata_json: expected ':'");
    ++i;
    ws();
    size_t v0 = i;
    skip_value();
    out[key] = s.substr(v0, i - v0);
    ws();
    if (i < s.size() && s[i] == ',') ++i;
  }
  return out;
}

int64_t meta_int(const std::map<std::string, std::string>& meta, const std::string& key) {
  auto it = meta.find(key);
  if (it == meta.end()) throw BadInput("model metadata lacks '" + key + "'");
  return std::stoll(it->second);
}

double median_ms(std::vector<double> t) {
  std::sort(t.begin(), t.end());
  return t.empty() ? 0.0 : t[t.size() / 2];
}

void print_floats(std::ostream& os, const torch::Tensor& t) {
  auto c = t.contiguous();
  const float* p = c.data_ptr<float>();
  char buf[32];
  os << '[';
  for (int64_t k = 0; k < c.numel(); ++k) {
    std::snprintf(buf, sizeof buf, "%.9g", static_cast<double>(p[k]));  // 9 digits: float32 round-trips exactly
    os << (k ? "," : "") << buf;
  }
  os << ']';
}

int run(int argc, char** argv) {
  if (argc < 3) throw BadInput("usage: coiler_predict MODEL.pt INPUTS.txt [--iterations N] [--warmup N]");
  std::string model_path = argv[1], input_path = argv[2];
  int iterations = 1000, warmup = 100;
  for (int a = 3; a < argc; a += 2) {
    std::string opt = argv[a];
    if (opt != "--iterations" && opt != "--warmup") throw BadInput("unknown option " + opt);
    int value = -1;
    try {
      value = a + 1 < argc ? std::stoi(argv[a + 1]) : -1;
    } catch (const std::exception&) {
    }
    if (value < 0) throw BadInput(opt + " needs a whole number >= 0");
    (opt == "--iterations" ? iterations : warmup) = value;
  }
  // One intra-op thread: a second one gave 30-600 ms spikes per prediction on 2 busy cores.
  at::set_num_threads(1);
  torch::NoGradGuard no_grad;

  torch::jit::Module module;
  try {
    module = torch::jit::load(model_path, torch::kCPU);
  } catch (const std::exception&) {
    throw BadInput(model_path + ": not a TorchScript model file (missing, corrupt or another format)");
  }
  if (!module.hasattr("metadata_json")) throw BadInput(model_path + ": no metadata_json attribute (not a coiler model)");
  const std::string meta_text = module.attr("metadata_json").toStringRef();
  auto meta = top_level_json(meta_text);
  if (meta["format"] != "\"coiler-pignn\"") throw BadInput(model_path + ": foreign model (format is not coiler-pignn)");
  if (meta_int(meta, "format_version") != 1)
    throw BadInput(model_path + ": format_version " + meta["format_version"] + " not supported (expected 1)");
  const int64_t N = meta_int(meta, "N"), d = meta_int(meta, "d"), m = meta_int(meta, "m"), n_u = meta_int(meta, "n_u");
  module.eval();
  // Freezing folds the weights into the graph (as coiler's Python loader does): same numbers, faster calls.
  module = torch::jit::freeze(module, std::vector<std::string>{"predict_with_jacobian"});

  std::ifstream in(input_path);
  if (!in) throw BadInput(input_path + ": cannot open inputs file");
  std::stringstream clean;
  for (std::string line; std::getline(in, line);) {
    auto hash = line.find('#');
    clean << (hash == std::string::npos ? line : line.substr(0, hash)) << '\n';
  }
  std::string magic;
  int64_t version = 0, cases = 0, M1 = 0, fN = 0, fd = 0, fnu = 0;
  clean >> magic >> version >> cases >> M1 >> fN >> fd >> fnu;
  if (!clean || magic != "coiler-predictor-inputs" || version != 1)
    throw BadInput(input_path + ": header must be 'coiler-predictor-inputs 1 CASES M1 N D NU'");
  if (M1 != m + 1 || fN != N || fd != d || fnu != n_u)
    throw BadInput(input_path + ": inputs are for (m+1, N, d, n_u) = (" + std::to_string(M1) + ", " + std::to_string(fN) + ", " +
                   std::to_string(fd) + ", " + std::to_string(fnu) + "), the model wants (" + std::to_string(m + 1) + ", " +
                   std::to_string(N) + ", " + std::to_string(d) + ", " + std::to_string(n_u) + ")");
  if (cases < 1) throw BadInput(input_path + ": CASES must be >= 1");
  std::vector<std::pair<torch::Tensor, torch::Tensor>> inputs;
  for (int64_t c = 0; c < cases; ++c) {
    auto h = torch::empty({m + 1, N, d}, torch::kFloat32);
    auto u = torch::empty({n_u}, torch::kFloat32);
    for (float* p = h.data_ptr<float>(); p != h.data_ptr<float>() + h.numel(); ++p) clean >> *p;
    for (float* p = u.data_ptr<float>(); p != u.data_ptr<float>() + u.numel(); ++p) clean >> *p;
    if (!clean) throw BadInput(input_path + ": case " + std::to_string(c) + " is short of numbers or has a non-number");
    inputs.emplace_back(h, u);
  }

  auto forward = module.get_method("forward");
  auto with_jacobian = module.get_method("predict_with_jacobian");
  std::ostringstream js;
  js << "{\"model\":\"" << model_path << "\",\"format_version\":" << meta_int(meta, "format_version") << ",\"N\":" << N
     << ",\"d\":" << d << ",\"m\":" << m << ",\"n_u\":" << n_u << ",\"threads\":" << at::get_num_threads() << ",\"cases\":[";
  for (size_t c = 0; c < inputs.size(); ++c) {
    auto out = with_jacobian({inputs[c].first, inputs[c].second}).toTuple();
    js << (c ? "," : "") << "{\"velocities_m_s\":";
    print_floats(js, out->elements()[0].toTensor());  // (N, d) row-major
    js << ",\"jacobian\":";
    print_floats(js, out->elements()[1].toTensor());  // (N*d, n_u) row-major
    js << '}';
  }
  js << "]";

  if (iterations > 0) {  // time on the first case: forward, then forward + Jacobian
    std::vector<torch::jit::IValue> args{inputs[0].first, inputs[0].second};
    std::vector<double> t_fwd, t_jac;
    for (auto [fn, times] : {std::pair{&forward, &t_fwd}, std::pair{&with_jacobian, &t_jac}}) {
      for (int k = 0; k < warmup; ++k) (*fn)(args);
      for (int k = 0; k < iterations; ++k) {
        auto t0 = std::chrono::steady_clock::now();
        (*fn)(args);
        times->push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      }
    }
    js << ",\"iterations\":" << iterations << ",\"forward_ms_median\":" << median_ms(t_fwd)
       << ",\"jacobian_ms_median\":" << median_ms(t_jac);
  }
  js << "}";
  std::cout << js.str() << std::endl;
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const BadInput& err) {
    std::cerr << "coiler_predict: error: " << err.what() << std::endl;
    return 2;
  } catch (const std::exception& err) {  // a model that refuses its input (wrong shape) raises here
    std::string what = err.what();
    std::cerr << "coiler_predict: error: " << what.substr(0, what.find('\n')) << std::endl;
    return 1;
  }
}
