// What the page (app.js) asks of each of its cards, in one place. A card overrides what it
// needs; the rest stay no-ops, so the page calls every card the same way.
//
// A method may return a promise, settled once the card has caught up. A card is an extra: it
// reports its own failures (on the card or in the console) instead of passing them on, so one
// card failing leaves the others and the slider working.

export class Panel {
  // Another run is shown (its id); what the card showed of the previous one goes stale.
  selectRun(_runId) {}

  // The slider moved: `checkpointStep` is the policy checkpoint of its interval, null before
  // the first one.
  show(_checkpointStep) {}

  // Read again from the server what the card shows.
  refresh() {}

  // A served run grew (a "run" event on /api/events); `summary` is its new /api/runs entry.
  runGrew(_summary) {}
}
