// One Adam update in PyTorch's form, shared by learn/adam.comp and the
// kernels that fuse the step into their backward pass (splat/project_bwd):
// m, v updated in place; returns the new parameter.
// bias1 = 1 - beta1^t, bias2 = 1 - beta2^t.
float adam_update(float p, float g, inout float m, inout float v, float lr, float beta1, float beta2, float eps,
                  float bias1, float bias2) {
  m = beta1 * m + (1.0 - beta1) * g;
  v = beta2 * v + (1.0 - beta2) * g * g;
  return p - lr * (m / bias1) / (sqrt(v / bias2) + eps);
}
