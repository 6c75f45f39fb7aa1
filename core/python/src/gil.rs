//! Waiting without the GIL: while the node blocks in the SDK (for frames, for a full
//! lossless consumer, for a source's next tick), the node's other Python threads run.

use pyo3::Python;

/// `f`'s result, with the GIL released while it runs.
pub fn released<T>(py: Python<'_>, f: impl FnOnce() -> T) -> T {
    /// A value that stays on this thread although pyo3 asks for `Send`.
    struct OnThisThread<V>(V);
    // SAFETY: `detach` runs the closure on the calling thread and returns before this
    // function does. What the closure touches is the SDK's single-threaded state (`Rc`s),
    // owned by `unsendable` classes: pyo3 refuses their use from any other thread, so no
    // other thread reaches that state while the GIL is released. No Python object is
    // touched without the GIL: the closures hold none.
    unsafe impl<V> Send for OnThisThread<V> {}
    let f = OnThisThread(f);
    let out = py.detach(move || {
        let f = f;
        OnThisThread((f.0)())
    });
    out.0
}
