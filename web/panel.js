// What the page (app.js) asks of each of its cards, in one place. A card overrides what it
// needs; the rest stay no-ops, so the page calls every card the same way. Every card is one row
// of app.js's `panels` list, the only list the page drives (docs/extending.md, "A new panel").
//
// A method may return a promise, settled once the card has caught up. A card is an extra: it
// reports its own failures (on the card or in the console) instead of passing them on, so one
// card failing leaves the others and the slider working.
//
// The page calls them in this order: `runsListed` (awaited), then, for each run it shows,
// `selectRun`, `runLoaded` (awaited), and `moveTo` and `show` at each slider position.

export class Panel {
  // The served runs were listed (`runs`: GET /api/runs), at start, when runs join and while the
  // shown run trains; never for a folder without runs. The page waits for it before it opens a
  // run, so a card may read here what it needs to answer `defaultRun`.
  runsListed(_runs) {}

  // The run the page opens when its address names none: `runId` as the cards before this one
  // left it (at first the first served run); a card may answer another.
  defaultRun(runId) {
    return runId;
  }

  // Another run is shown (its id); what the card showed of the previous one goes stale.
  selectRun(_runId) {}

  // The shown run's data was read, on opening it and again each time it grew: `run` is its
  // `id`, its `timeline` (GET /api/runs/{id}/timeline, whose steps are the slider's) and its
  // `stages`. What a card draws over the whole run it draws here.
  runLoaded(_run) {}

  // The slider moved to the causal interval at `step`: called at once, before that interval's
  // view (`show`) arrives.
  moveTo(_step) {}

  // The slider's interval: `view` is GET /api/runs/{id}/intervals/{step}, with its `step`, its
  // policy checkpoint `checkpoint_step` (null before the first) and the weights and effects there.
  show(_view) {}

  // Read again from the server what the card shows: once the page has shown its first run (a
  // card over every served run loads after the shown run's own data).
  refresh() {}

  // A served run grew (a "run" event on /api/events); `summary` is its new /api/runs entry.
  runGrew(_summary) {}
}
