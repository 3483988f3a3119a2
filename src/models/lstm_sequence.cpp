#include "vln/models/lstm_sequence.hpp"

#include <ATen/Dispatch.h>

#include <vector>

#include "vln/core/error.hpp"

namespace vln::models {
namespace {

using torch::Tensor;
using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

// Which steps leave some row frozen: those need the masked update, the others skip it.
std::vector<bool> partly_inactive_steps(const Tensor& active, std::int64_t steps) {
  std::vector<bool> out(static_cast<std::size_t>(steps), false);
  if (active.numel() == 0) return out;
  auto all_on = active.all(0).to(torch::kCPU);
  auto on = all_on.accessor<bool, 1>();
  for (std::int64_t t = 0; t < steps; ++t) out[static_cast<std::size_t>(t)] = !on[t];
  return out;
}

// One step's tensors, time-major slices of the saved buffers. `gates` holds the activations
// i, f, g, o ([B, 4H]) once the step has run; `cell` and `state` are c_t and h_t as the
// sequence carries them (a frozen row keeps c_{t-1}, h_{t-1}); `tanh_cell` is tanh of the
// updated cell and `output` h_t of the update (0 on frozen rows).
struct Step {
  Tensor gates, cell, tanh_cell, state, output, on;  // on: [B] bool, or undefined (all active)
};

// ---- The elementwise parts: plain loops on the CPU, ATen ops elsewhere -----------------------

bool portable_kernels = false;  // use_portable_lstm_kernels

bool cpu_loops(const Tensor& t) {
  return t.is_cpu() && !portable_kernels;
}

template <typename T>
void update_cell_cpu(const Step& s, const Tensor& c_prev, std::int64_t hidden) {
  const auto batch = s.cell.size(0);
  const T* g = s.gates.data_ptr<T>();
  const T* cp = c_prev.data_ptr<T>();
  T* c = s.cell.data_ptr<T>();
  const bool* on = s.on.defined() ? s.on.data_ptr<bool>() : nullptr;
  for (std::int64_t b = 0; b < batch; ++b) {
    const T *i = g + b * 4 * hidden, *f = i + hidden, *cand = f + hidden;
    const T* prev = cp + b * hidden;
    T* out = c + b * hidden;
    if (on && !on[b]) {
      for (std::int64_t j = 0; j < hidden; ++j) out[j] = prev[j];
    } else {
      for (std::int64_t j = 0; j < hidden; ++j) out[j] = f[j] * prev[j] + i[j] * cand[j];
    }
  }
}

template <typename T>
void update_state_cpu(const Step& s, const Tensor& h_prev, std::int64_t hidden) {
  const auto batch = s.cell.size(0);
  const T* g = s.gates.data_ptr<T>();
  const T* tc = s.tanh_cell.data_ptr<T>();
  const T* hp = h_prev.data_ptr<T>();
  T* h = s.state.data_ptr<T>();
  T* y = s.output.data_ptr<T>();
  const bool* on = s.on.defined() ? s.on.data_ptr<bool>() : nullptr;
  for (std::int64_t b = 0; b < batch; ++b) {
    const T* o = g + b * 4 * hidden + 3 * hidden;
    const auto row = b * hidden;
    if (on && !on[b]) {
      for (std::int64_t j = 0; j < hidden; ++j) {
        h[row + j] = hp[row + j];
        y[row + j] = 0;
      }
    } else {
      for (std::int64_t j = 0; j < hidden; ++j) h[row + j] = y[row + j] = o[j] * tc[row + j];
    }
  }
}

void run_step(const Step& s, const Tensor& c_prev, const Tensor& h_prev, std::int64_t hidden) {
  s.gates.narrow(1, 0, 2 * hidden).sigmoid_();
  s.gates.narrow(1, 2 * hidden, hidden).tanh_();
  s.gates.narrow(1, 3 * hidden, hidden).sigmoid_();
  if (cpu_loops(s.gates)) {
    AT_DISPATCH_FLOATING_TYPES(s.gates.scalar_type(), "lstm_cell",
                               [&] { update_cell_cpu<scalar_t>(s, c_prev, hidden); });
    torch::tanh_out(const_cast<Tensor&>(s.tanh_cell), s.cell);
    AT_DISPATCH_FLOATING_TYPES(s.gates.scalar_type(), "lstm_state",
                               [&] { update_state_cpu<scalar_t>(s, h_prev, hidden); });
    return;
  }
  auto i = s.gates.narrow(1, 0, hidden), f = s.gates.narrow(1, hidden, hidden),
       cand = s.gates.narrow(1, 2 * hidden, hidden), o = s.gates.narrow(1, 3 * hidden, hidden);
  auto c_next = f * c_prev + i * cand;
  torch::tanh_out(const_cast<Tensor&>(s.tanh_cell), c_next);
  auto h_next = o * s.tanh_cell;
  if (!s.on.defined()) {
    s.cell.copy_(c_next);
    s.state.copy_(h_next);
    s.output.copy_(h_next);
    return;
  }
  auto on = s.on.unsqueeze(1);
  s.cell.copy_(torch::where(on, c_next, c_prev));
  s.state.copy_(torch::where(on, h_next, h_prev));
  s.output.copy_(h_next * on);
}

// Back through one step: from dh, dc (the gradients of h_t, c_t) and dy (of the step's output;
// undefined when none) to the gates' pre-activation gradients `d_gates` [B, 4H], dc becoming
// dc_{t-1} and `keep` the part of dh_{t-1} that frozen rows pass straight through.
template <typename T>
void step_back_cpu(const Step& s, const Tensor& c_prev, const Tensor& dy, const Tensor& dh,
                   Tensor& dc, Tensor& d_gates, Tensor& keep, std::int64_t hidden) {
  const auto batch = s.cell.size(0);
  const T* g = s.gates.data_ptr<T>();
  const T* tcs = s.tanh_cell.data_ptr<T>();
  const T* cps = c_prev.data_ptr<T>();
  const T* dys = dy.defined() ? dy.data_ptr<T>() : nullptr;
  const T* dhs = dh.data_ptr<T>();
  T* dcs = dc.data_ptr<T>();
  T* dg = d_gates.data_ptr<T>();
  T* kp = keep.data_ptr<T>();
  const bool* on = s.on.defined() ? s.on.data_ptr<bool>() : nullptr;
  for (std::int64_t b = 0; b < batch; ++b) {
    const auto row = b * hidden, grow = b * 4 * hidden;
    if (on && !on[b]) {
      for (std::int64_t j = 0; j < 4 * hidden; ++j) dg[grow + j] = 0;
      for (std::int64_t j = 0; j < hidden; ++j) kp[row + j] = dhs[row + j];
      continue;  // dc passes through unchanged
    }
    const T *i = g + grow, *f = i + hidden, *cand = f + hidden, *o = cand + hidden;
    T *di = dg + grow, *df = di + hidden, *dcand = df + hidden, *d_o = dcand + hidden;
    for (std::int64_t j = 0; j < hidden; ++j) {
      const T tc = tcs[row + j];
      const T dhn = dys ? dhs[row + j] + dys[row + j] : dhs[row + j];
      const T dct = dcs[row + j] + dhn * o[j] * (1 - tc * tc);
      d_o[j] = dhn * tc * o[j] * (1 - o[j]);
      di[j] = dct * cand[j] * i[j] * (1 - i[j]);
      df[j] = dct * cps[row + j] * f[j] * (1 - f[j]);
      dcand[j] = dct * i[j] * (1 - cand[j] * cand[j]);
      dcs[row + j] = dct * f[j];
      kp[row + j] = 0;
    }
  }
}

void step_back(const Step& s, const Tensor& c_prev, const Tensor& dy, const Tensor& dh, Tensor& dc,
               Tensor& d_gates, Tensor& keep, std::int64_t hidden) {
  if (cpu_loops(s.gates)) {
    AT_DISPATCH_FLOATING_TYPES(s.gates.scalar_type(), "lstm_step_back", [&] {
      step_back_cpu<scalar_t>(s, c_prev, dy, dh, dc, d_gates, keep, hidden);
    });
    return;
  }
  auto i = s.gates.narrow(1, 0, hidden), f = s.gates.narrow(1, hidden, hidden),
       cand = s.gates.narrow(1, 2 * hidden, hidden), o = s.gates.narrow(1, 3 * hidden, hidden);
  auto on = s.on.defined() ? s.on.unsqueeze(1).to(dh.scalar_type()) : Tensor();
  auto dhn = dy.defined() ? dh + dy : dh;
  auto dcn = dc;
  if (on.defined()) {
    dhn = dhn * on;
    dcn = dc * on;
  }
  const auto& tc = s.tanh_cell;
  auto dct = dcn + dhn * o * (1 - tc * tc);
  d_gates.narrow(1, 0, hidden).copy_(dct * cand * i * (1 - i));
  d_gates.narrow(1, hidden, hidden).copy_(dct * c_prev * f * (1 - f));
  d_gates.narrow(1, 2 * hidden, hidden).copy_(dct * i * (1 - cand * cand));
  d_gates.narrow(1, 3 * hidden, hidden).copy_(dhn * tc * o * (1 - o));
  auto dc_prev = dct * f;
  if (on.defined()) {
    keep.copy_(dh * (1 - on));
    dc_prev.addcmul_(dc, 1 - on);
  } else {
    keep.zero_();
  }
  dc.copy_(dc_prev);
}

// ---- The sequence as one autograd node ---------------------------------------------------------

// How the rows are visited. When the batch's rows can be ordered so that every step's active
// rows are a prefix (sequences frozen after their end, or, reversed, before their start: what
// packing a batch gives), `order` is that permutation (undefined: the identity) and `rows` the
// prefix length per step, so each step's GEMM and elementwise pass touch only running rows, as
// a packed LSTM does. Otherwise `rows` is empty and every step runs all rows with the mask.
struct Schedule {
  Tensor order, inverse;
  std::vector<std::int64_t> rows;
  Tensor running;  ///< packed with padding: the time-major flat positions (t B + row) that run
  bool packed() const { return !rows.empty(); }
  /// x [L B, D] -> its running positions' rows (all of them when nothing is padding)
  Tensor running_rows(const Tensor& x) const {
    return running.defined() ? x.index_select(0, running) : x;
  }
  Tensor to_schedule(const Tensor& t, std::int64_t dim) const {
    return order.defined() ? t.index_select(dim, order) : t;
  }
  Tensor to_caller(const Tensor& t, std::int64_t dim) const {
    return order.defined() ? t.index_select(dim, inverse) : t;
  }
};

Schedule schedule_of(const Tensor& active, std::int64_t batch, std::int64_t steps) {
  Schedule s;
  if (active.numel() == 0) {
    s.rows.assign(static_cast<std::size_t>(steps), batch);
    return s;
  }
  auto order = std::get<1>(torch::sort(active.sum(1), /*stable=*/true, 0, /*descending=*/true));
  auto sorted = active.index_select(0, order);
  auto running = sorted.sum(0);  // [L]
  auto prefix = torch::arange(batch, running.options()).unsqueeze(1).lt(running.unsqueeze(0));
  if (!sorted.equal(prefix)) return s;
  auto counts = running.to(torch::kCPU, torch::kLong);
  s.rows.assign(counts.data_ptr<std::int64_t>(), counts.data_ptr<std::int64_t>() + steps);
  std::vector<std::int64_t> positions;
  for (std::int64_t t = 0; t < steps; ++t)
    for (std::int64_t r = 0; r < s.rows[static_cast<std::size_t>(t)]; ++r)
      positions.push_back(t * batch + r);
  if (static_cast<std::int64_t>(positions.size()) < steps * batch)
    s.running = torch::tensor(positions, torch::kLong).to(active.device());
  if (!order.equal(torch::arange(batch, order.options()))) {
    s.order = order;
    s.inverse = torch::argsort(order);
  }
  return s;
}

// The forward pass runs without recording, into preallocated time-major buffers; the backward
// pass is back-propagation through time by hand: per step one elementwise pass and one GEMM
// (dh_{t-1} = d_gates W_hh), then dX, dW_ih and dW_hh as one GEMM each over every step.
// Saved: the gate activations, every c_t, tanh of every update and every h_{t-1}, in the
// schedule's row order.
class LstmSequenceFunction : public torch::autograd::Function<LstmSequenceFunction> {
 public:
  // inputs [B, L, I]; h0, c0 [B, H]; w_ih [4H, I]; w_hh [4H, H]; b_ih, b_hh [4H]; active [B, L]
  // bool or empty (every step active). Returns outputs [B, L, H], h [B, H], c [B, H].
  static variable_list forward(AutogradContext* ctx, const Tensor& inputs, const Tensor& h0,
                               const Tensor& c0, const Tensor& w_ih, const Tensor& w_hh,
                               const Tensor& b_ih, const Tensor& b_hh, const Tensor& active) {
    const auto batch = inputs.size(0), steps = inputs.size(1), hidden = h0.size(1);
    const auto plan = schedule_of(active, batch, steps);
    // The input projection of the running positions only (a packed batch's GEMM); the gates of
    // padding positions stay unwritten: no step reads them.
    auto x = plan.running_rows(
        plan.to_schedule(inputs, 0).transpose(0, 1).reshape({steps * batch, inputs.size(2)}));
    auto projected = torch::addmm(b_ih + b_hh, x, w_ih.t());
    auto gates = projected;
    if (plan.running.defined()) {
      gates = torch::empty({steps * batch, 4 * hidden}, projected.options());
      gates.index_copy_(0, plan.running, projected);
    }
    gates = gates.view({steps, batch, 4 * hidden});
    auto cells = torch::empty({steps + 1, batch, hidden}, h0.options());   // c_{t-1} per step
    auto states = torch::empty({steps + 1, batch, hidden}, h0.options());  // h_{t-1} per step
    auto tanh_cells = torch::empty({steps, batch, hidden}, h0.options());
    auto outputs = torch::empty({steps, batch, hidden}, h0.options());
    cells[0].copy_(plan.to_schedule(c0, 0));
    states[0].copy_(plan.to_schedule(h0, 0));
    const auto w_hh_t = w_hh.t();
    const auto partly = plan.packed() ? std::vector<bool>() : partly_inactive_steps(active, steps);
    for (std::int64_t t = 0; t < steps; ++t) {
      const auto n = plan.packed() ? plan.rows[static_cast<std::size_t>(t)] : batch;
      if (n < batch) {  // packed: the finished rows keep their state
        states[t + 1].narrow(0, n, batch - n).copy_(states[t].narrow(0, n, batch - n));
        cells[t + 1].narrow(0, n, batch - n).copy_(cells[t].narrow(0, n, batch - n));
        outputs[t].narrow(0, n, batch - n).zero_();
        if (n == 0) continue;
      }
      Step s{gates[t].narrow(0, 0, n),      cells[t + 1].narrow(0, 0, n),
             tanh_cells[t].narrow(0, 0, n), states[t + 1].narrow(0, 0, n),
             outputs[t].narrow(0, 0, n),    Tensor()};
      if (!plan.packed() && partly[static_cast<std::size_t>(t)])
        s.on = active.select(1, t).contiguous();
      s.gates.addmm_(states[t].narrow(0, 0, n), w_hh_t);
      run_step(s, cells[t].narrow(0, 0, n), states[t].narrow(0, 0, n), hidden);
    }
    ctx->save_for_backward({x, w_ih, w_hh, gates, cells, tanh_cells, states, active});
    return {plan.to_caller(outputs, 1).transpose(0, 1).contiguous(),
            plan.to_caller(states[steps], 0).clone(), plan.to_caller(cells[steps], 0).clone()};
  }

  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    const auto saved = ctx->get_saved_variables();
    const auto &x = saved[0], &w_ih = saved[1], &w_hh = saved[2], &gates = saved[3],
               &cells = saved[4], &tanh_cells = saved[5], &states = saved[6], &active = saved[7];
    const auto steps = gates.size(0), batch = gates.size(1), hidden = states.size(2);
    const auto plan = schedule_of(active, batch, steps);
    auto zeros = [&] { return torch::zeros({batch, hidden}, states.options()); };
    // [L, B, H] contiguous in the schedule's order, or undefined when no output has a gradient
    auto dy =
        grads[0].defined() ? plan.to_schedule(grads[0], 0).transpose(0, 1).contiguous() : Tensor();
    Tensor dh = grads[1].defined() ? plan.to_schedule(grads[1], 0).contiguous().clone() : zeros();
    Tensor dc = grads[2].defined() ? plan.to_schedule(grads[2], 0).contiguous().clone() : zeros();
    Tensor keep = zeros();
    auto d_gates = torch::empty_like(gates);
    const auto partly = plan.packed() ? std::vector<bool>() : partly_inactive_steps(active, steps);
    for (std::int64_t t = steps - 1; t >= 0; --t) {
      const auto n = plan.packed() ? plan.rows[static_cast<std::size_t>(t)] : batch;
      auto dg = d_gates[t];
      if (n < batch) {  // packed: finished rows pass dh, dc straight through
        dg.narrow(0, n, batch - n).zero_();
        if (n == 0) continue;
      }
      Step s{gates[t].narrow(0, 0, n),
             cells[t + 1].narrow(0, 0, n),
             tanh_cells[t].narrow(0, 0, n),
             states[t + 1].narrow(0, 0, n),
             Tensor(),
             Tensor()};
      if (!plan.packed() && partly[static_cast<std::size_t>(t)])
        s.on = active.select(1, t).contiguous();
      auto dh_n = dh.narrow(0, 0, n), dc_n = dc.narrow(0, 0, n), dg_n = dg.narrow(0, 0, n),
           keep_n = keep.narrow(0, 0, n);
      step_back(s, cells[t].narrow(0, 0, n), dy.defined() ? dy[t].narrow(0, 0, n) : Tensor(), dh_n,
                dc_n, dg_n, keep_n, hidden);
      torch::addmm_out(dh_n, keep_n, dg_n, w_hh);  // dh_{t-1}
    }
    // The weight-sized products over the running positions only (padding's gradients are 0).
    auto flat = plan.running_rows(d_gates.view({steps * batch, 4 * hidden}));
    auto d_x = torch::mm(flat, w_ih);
    if (plan.running.defined())
      d_x =
          torch::zeros({steps * batch, x.size(1)}, d_x.options()).index_copy_(0, plan.running, d_x);
    auto d_inputs = plan.to_caller(d_x.view({steps, batch, -1}), 1).transpose(0, 1).contiguous();
    auto d_w_ih = torch::mm(flat.t(), x);
    auto d_w_hh = torch::mm(
        flat.t(), plan.running_rows(states.narrow(0, 0, steps).reshape({steps * batch, hidden})));
    auto d_bias = flat.sum(0);
    return {d_inputs,
            plan.to_caller(dh, 0),
            plan.to_caller(dc, 0),
            d_w_ih,
            d_w_hh,
            d_bias,
            d_bias.clone(),
            Tensor()};
  }
};

}  // namespace

void use_portable_lstm_kernels(bool on) {
  portable_kernels = on;
}

LstmWeights lstm_weights(torch::nn::LSTMCell& cell) {
  return {cell->weight_ih, cell->weight_hh, cell->bias_ih, cell->bias_hh};
}

LstmWeights lstm_weights(torch::nn::LSTM& lstm) {
  const auto& options = lstm->options;
  VLN_CHECK(options.num_layers() == 1 && !options.bidirectional() && options.bias() &&
                options.proj_size() == 0,
            "run_lstm takes one unidirectional layer with biases");
  auto params = lstm->named_parameters(/*recurse=*/false);
  return {params["weight_ih_l0"], params["weight_hh_l0"], params["bias_ih_l0"],
          params["bias_hh_l0"]};
}

LstmSequence run_lstm(const LstmWeights& weights, const torch::Tensor& inputs,
                      const torch::Tensor& h0, const torch::Tensor& c0,
                      const torch::Tensor& active) {
  VLN_CHECK(inputs.dim() == 3 && h0.dim() == 2 && h0.sizes() == c0.sizes() &&
                (!active.defined() || active.sizes() == inputs.sizes().slice(0, 2)),
            "inputs " << inputs.sizes() << " h0 " << h0.sizes() << " c0 " << c0.sizes());
  VLN_CHECK(inputs.size(1) > 0, "an empty sequence");
  // No mask: an empty one (an undefined tensor cannot be an autograd function's input).
  auto mask = active.defined() ? active.to(torch::kBool) : torch::empty({0}, torch::kBool);
  auto out = LstmSequenceFunction::apply(inputs, h0, c0, weights.w_ih, weights.w_hh, weights.b_ih,
                                         weights.b_hh, mask);
  return {out[0], out[1], out[2]};
}

LstmSequence run_lstm(torch::nn::LSTMCell& cell, const torch::Tensor& inputs,
                      const torch::Tensor& h0, const torch::Tensor& c0,
                      const torch::Tensor& active) {
  return run_lstm(lstm_weights(cell), inputs, h0, c0, active);
}

}  // namespace vln::models
