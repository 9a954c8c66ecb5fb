//! Flat access to a module's parameters in visit order: read them, overwrite them, or update
//! each from its gradient.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::tensor::{Gradients, Tensor, TensorData};

struct Reader {
    out: Vec<Vec<f32>>,
}

impl ModuleVisitor for Reader {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        self.out.push(to_vec(&param.val()));
    }
}

fn to_vec<const D: usize>(t: &Tensor<D>) -> Vec<f32> {
    t.to_data()
        .convert::<f32>()
        .try_to_vec()
        .expect("float tensor converts to f32")
}

/// Every parameter's values (burn layout), in visit order.
pub fn param_values<M: Module>(module: &M) -> Vec<Vec<f32>> {
    let mut r = Reader { out: Vec::new() };
    module.visit(&mut r);
    r.out
}

/// Shapes of every parameter (burn layout), in visit order.
pub fn param_shapes<M: Module>(module: &M) -> Vec<Vec<usize>> {
    struct Shapes(Vec<Vec<usize>>);
    impl ModuleVisitor for Shapes {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            self.0.push(param.val().dims().to_vec());
        }
    }
    let mut s = Shapes(Vec::new());
    module.visit(&mut s);
    s.0
}

struct Updater<'a, F: FnMut(usize, &mut [f32], &[f32])> {
    grads: Option<&'a Gradients>,
    values: Option<&'a [Vec<f32>]>,
    index: usize,
    update: F,
}

impl<F: FnMut(usize, &mut [f32], &[f32])> ModuleMapper for Updater<'_, F> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let i = self.index;
        self.index += 1;
        let (id, tensor, mapper) = param.consume();
        let dims = tensor.dims();
        let device = tensor.device();
        let require_grad = tensor.is_require_grad();
        let mut values = match self.values {
            Some(v) => v[i].clone(),
            None => to_vec(&tensor),
        };
        if let Some(grads) = self.grads {
            let Some(g) = tensor.grad(grads) else {
                return Param::from_mapped_value(id, tensor, mapper);
            };
            (self.update)(i, &mut values, &to_vec(&g));
        }
        let mut fresh = Tensor::<D>::from_data(TensorData::new(values, dims), &device);
        if require_grad {
            fresh = fresh.require_grad();
        }
        Param::from_mapped_value(id, fresh, mapper)
    }
}

/// Apply `update(i, values, grad)` to every parameter that has a gradient in `grads`.
pub fn update_params<M: Module>(
    module: M,
    grads: &Gradients,
    update: impl FnMut(usize, &mut [f32], &[f32]),
) -> M {
    let mut u = Updater {
        grads: Some(grads),
        values: None,
        index: 0,
        update,
    };
    module.map(&mut u)
}

/// Overwrite every parameter with `values` (visit order, burn layout; sizes must match).
pub fn set_params<M: Module>(module: M, values: &[Vec<f32>]) -> M {
    let mut u = Updater {
        grads: None,
        values: Some(values),
        index: 0,
        update: |_: usize, _: &mut [f32], _: &[f32]| {},
    };
    module.map(&mut u)
}
