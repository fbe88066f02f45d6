// The two ways the cards wait before asking the server again.

// `fn` runs `ms` after the latest call: each call restarts the wait; `.cancel()` drops it.
export function debounce(fn, ms) {
  let timer = null;
  const call = () => {
    clearTimeout(timer);
    timer = setTimeout(fn, ms);
  };
  call.cancel = () => clearTimeout(timer);
  return call;
}

// `fn` runs `ms` after the first call; calls while it waits fold into that one run, so a stream
// of events (a training run reports every 0.5 s) costs one reload per `ms`.
export function coalesce(fn, ms) {
  let timer = null;
  return () => {
    if (timer !== null) return;
    timer = setTimeout(() => {
      timer = null;
      fn();
    }, ms);
  };
}
