#include "vln/models/dot_attention.hpp"

#include <ATen/Dispatch.h>

#include <cmath>
#include <limits>
#include <vector>

#include "vln/core/error.hpp"

namespace vln::models {
namespace {

using torch::Tensor;
using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

// Eight partial sums, so the compiler vectorises the dot product without reassociating a
// single running sum (strict floating point forbids that).
template <typename T>
T dot(const T* __restrict__ a, const T* __restrict__ b, std::int64_t n) {
  T partial[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  std::int64_t i = 0;
  for (; i + 8 <= n; i += 8)
    for (int k = 0; k < 8; ++k) partial[k] += a[i + k] * b[i + k];
  T total = 0;
  for (int k = 0; k < 8; ++k) total += partial[k];
  for (; i < n; ++i) total += a[i] * b[i];
  return total;
}

// y += alpha x
template <typename T>
void axpy(T alpha, const T* __restrict__ x, T* __restrict__ y, std::int64_t n) {
  for (std::int64_t i = 0; i < n; ++i) y[i] += alpha * x[i];
}

template <typename T>
void forward_cpu(const Tensor& query, const Tensor& rows, const Tensor& mask, Tensor& weighted,
                 Tensor& weights) {
  const auto batch = rows.size(0), length = rows.size(1), dim = rows.size(2);
  const T* q = query.data_ptr<T>();
  const T* r = rows.data_ptr<T>();
  const bool* m = mask.data_ptr<bool>();
  T* out = weighted.data_ptr<T>();
  T* w = weights.data_ptr<T>();
  for (std::int64_t b = 0; b < batch; ++b) {
    const T* qb = q + b * dim;
    const T* rb = r + b * length * dim;
    T* wb = w + b * length;
    T top = -std::numeric_limits<T>::infinity();
    for (std::int64_t l = 0; l < length; ++l) {
      wb[l] = m[b * length + l] ? -std::numeric_limits<T>::infinity() : dot(rb + l * dim, qb, dim);
      top = std::max(top, wb[l]);
    }
    T total = 0;
    for (std::int64_t l = 0; l < length; ++l) total += (wb[l] = std::exp(wb[l] - top));
    T* ob = out + b * dim;
    for (std::int64_t d = 0; d < dim; ++d) ob[d] = 0;
    for (std::int64_t l = 0; l < length; ++l) {
      wb[l] /= total;
      axpy(wb[l], rb + l * dim, ob, dim);
    }
  }
}

// From the gradients of weighted (g_out [B, D]) and of weights (g_w [B, L], may be undefined)
// to those of query and rows (g_rows undefined: the rows need none, e.g. fixed features, and
// the [B, L, D] gradient is neither allocated nor written). A batch row's rows are read twice,
// the second time from cache.
template <typename T>
void backward_cpu(const Tensor& query, const Tensor& rows, const Tensor& weights,
                  const Tensor& g_out, const Tensor& g_w, Tensor& g_query, Tensor& g_rows) {
  const auto batch = rows.size(0), length = rows.size(1), dim = rows.size(2);
  const T* q = query.data_ptr<T>();
  const T* r = rows.data_ptr<T>();
  const T* w = weights.data_ptr<T>();
  const T* go = g_out.data_ptr<T>();
  const T* gw = g_w.defined() ? g_w.data_ptr<T>() : nullptr;
  T* gq = g_query.data_ptr<T>();
  T* gr = g_rows.defined() ? g_rows.data_ptr<T>() : nullptr;
  std::vector<T> g_scores(static_cast<std::size_t>(length));
  for (std::int64_t b = 0; b < batch; ++b) {
    const T *qb = q + b * dim, *rb = r + b * length * dim, *wb = w + b * length,
            *gob = go + b * dim;
    T weighted_g = 0;  // sum_l w_l g_l: the softmax's backward
    for (std::int64_t l = 0; l < length; ++l) {
      const T g = (gw ? gw[b * length + l] : 0) + dot(gob, rb + l * dim, dim);
      g_scores[static_cast<std::size_t>(l)] = g;
      weighted_g += wb[l] * g;
    }
    T* gqb = gq + b * dim;
    for (std::int64_t d = 0; d < dim; ++d) gqb[d] = 0;
    for (std::int64_t l = 0; l < length; ++l) {
      const T gs = wb[l] * (g_scores[static_cast<std::size_t>(l)] - weighted_g);
      axpy(gs, rb + l * dim, gqb, dim);
      if (!gr) continue;
      T* __restrict__ grl = gr + (b * length + l) * dim;
      for (std::int64_t d = 0; d < dim; ++d) grl[d] = wb[l] * gob[d] + gs * qb[d];
    }
  }
}

class DotAttentionFunction : public torch::autograd::Function<DotAttentionFunction> {
 public:
  static variable_list forward(AutogradContext* ctx, const Tensor& query, const Tensor& rows,
                               const Tensor& pad_mask) {
    auto q = query.contiguous(), r = rows.contiguous(), m = pad_mask.contiguous();
    auto weighted = torch::empty({r.size(0), r.size(2)}, r.options());
    auto weights = torch::empty({r.size(0), r.size(1)}, r.options());
    AT_DISPATCH_FLOATING_TYPES(r.scalar_type(), "dot_attention",
                               [&] { forward_cpu<scalar_t>(q, r, m, weighted, weights); });
    ctx->save_for_backward({q, r, weights});
    return {weighted, weights};
  }

  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    const auto saved = ctx->get_saved_variables();
    const auto &q = saved[0], &r = saved[1], &weights = saved[2];
    auto g_out = grads[0].defined() ? grads[0].contiguous() : torch::zeros_like(q);
    auto g_w = grads[1].defined() ? grads[1].contiguous() : Tensor();
    auto g_query = torch::empty_like(q);
    auto g_rows = ctx->needs_input_grad(1) ? torch::empty_like(r) : Tensor();
    AT_DISPATCH_FLOATING_TYPES(r.scalar_type(), "dot_attention_backward", [&] {
      backward_cpu<scalar_t>(q, r, weights, g_out, g_w, g_query, g_rows);
    });
    return {g_query, g_rows, Tensor()};
  }
};

}  // namespace

std::pair<torch::Tensor, torch::Tensor> dot_attention_plain(const torch::Tensor& query,
                                                            const torch::Tensor& rows,
                                                            const torch::Tensor& pad_mask) {
  auto scores = (rows * query.unsqueeze(1)).sum(2);  // [B, L]
  scores = scores.masked_fill(pad_mask, -std::numeric_limits<float>::infinity());
  auto weights = torch::softmax(scores, 1);
  return {(rows * weights.unsqueeze(2)).sum(1), weights};
}

std::pair<torch::Tensor, torch::Tensor> dot_attention(const torch::Tensor& query,
                                                      const torch::Tensor& rows,
                                                      const torch::Tensor& pad_mask) {
  VLN_CHECK(
      query.dim() == 2 && rows.dim() == 3 && pad_mask.dim() == 2 && rows.size(0) == query.size(0) &&
          rows.size(2) == query.size(1) && pad_mask.sizes() == rows.sizes().slice(0, 2),
      "query " << query.sizes() << " rows " << rows.sizes() << " pad_mask " << pad_mask.sizes());
  if (!rows.is_cpu()) return dot_attention_plain(query, rows, pad_mask);
  auto out = DotAttentionFunction::apply(query, rows, pad_mask.to(torch::kBool));
  return {out[0], out[1]};
}

}  // namespace vln::models
