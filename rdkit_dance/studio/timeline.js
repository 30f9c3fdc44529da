// The beat timeline of the studio and of lesson 05's walk editor (an anywidget module).
//
// Draws the song's waveform with its beats and, above it, one key-motion thumbnail per beat.
// Clicking a beat (its thumbnail or its line) sets `selected`; the kernel shows that beat's
// candidates. Pinned beats have a pin mark, locked first/last beats a lock mark, and the spans
// the next "generate" will decode again are shaded. Everything is drawn from the model's
// traits, so a re-render (a new view of the same widget) shows the same picture. Its colours
// are the model's `colors` (rdkit_dance.views.theme.STUDIO): CSS variables for studio.css,
// and the canvas's fill styles.

// The theme's colours as --rd-studio-<name> CSS variables on the widget's element.
function setColors(el, colors) {
  for (const [name, value] of Object.entries(colors || {}))
    el.style.setProperty(`--rd-studio-${name}`, value);
}

function render({ model, el }) {
  el.classList.add("rd-timeline");
  const colors = () => model.get("colors");
  setColors(el, colors());
  const scroller = document.createElement("div");
  scroller.className = "rd-tl-scroller";
  const inner = document.createElement("div");
  inner.className = "rd-tl-inner";
  const beatsRow = document.createElement("div");
  beatsRow.className = "rd-tl-beats";
  const canvas = document.createElement("canvas");
  canvas.className = "rd-tl-wave";
  inner.append(beatsRow, canvas);
  scroller.append(inner);
  const caption = document.createElement("div");
  caption.className = "rd-tl-caption";
  el.append(scroller, caption);

  const THUMB = () => model.get("thumb_px");
  const WAVE_H = 64;

  function x(t) { return t * model.get("px_per_s"); }

  function drawWave() {
    const dur = model.get("duration");
    const width = Math.max(1, Math.ceil(x(dur)));
    inner.style.width = width + "px";
    canvas.width = width;
    canvas.height = WAVE_H;
    canvas.style.width = width + "px";
    canvas.style.height = WAVE_H + "px";
    const ctx = canvas.getContext("2d");
    ctx.clearRect(0, 0, width, WAVE_H);
    ctx.fillStyle = colors().placeholder;
    ctx.fillRect(0, 0, width, WAVE_H);
    // Spans the next generation decodes again: shaded.
    const times = model.get("beat_times");
    ctx.fillStyle = colors().dirty;
    for (const k of model.get("dirty")) {
      if (k >= 0 && k + 1 < times.length) ctx.fillRect(x(times[k]), 0, x(times[k + 1]) - x(times[k]), WAVE_H);
    }
    // The waveform: min/max per column.
    const wave = model.get("waveform");
    const cols = wave.length / 2;
    if (cols > 0) {
      ctx.fillStyle = colors().wave;
      const mid = WAVE_H / 2, colW = width / cols;
      for (let i = 0; i < cols; i++) {
        const lo = wave[2 * i], hi = wave[2 * i + 1];
        ctx.fillRect(i * colW, mid - hi * mid, Math.max(1, colW), Math.max(1, (hi - lo) * mid));
      }
    }
    // Beats: a line each; the selected one in the selection's colour.
    const sel = model.get("selected");
    for (let i = 0; i < times.length; i++) {
      ctx.fillStyle = i === sel ? colors().selected : colors().beat;
      ctx.fillRect(Math.round(x(times[i])), 0, i === sel ? 2 : 1, WAVE_H);
    }
  }

  function drawBeats() {
    const times = model.get("beat_times"), labels = model.get("labels");
    const thumbs = model.get("thumbs"), pinned = new Set(model.get("pinned"));
    const locked = model.get("locked"), sel = model.get("selected"), size = THUMB();
    beatsRow.style.height = size + 16 + "px";
    beatsRow.replaceChildren();
    for (let i = 0; i < times.length; i++) {
      const b = document.createElement("div");
      b.className = "rd-tl-beat";
      if (i === sel) b.classList.add("rd-tl-selected");
      if (pinned.has(i)) b.classList.add("rd-tl-pinned");
      if ((i === 0 && locked[0]) || (i === times.length - 1 && locked[1])) b.classList.add("rd-tl-locked");
      b.dataset.beat = i;
      b.title = `beat ${i} at ${times[i].toFixed(2)} s: ${labels[i] || ""}`;
      b.style.left = Math.round(x(times[i]) - size / 2) + "px";
      b.style.width = size + "px";
      const src = thumbs[labels[i]];
      if (src) {
        const img = document.createElement("img");
        img.src = src;
        img.width = size;
        img.height = size;
        img.draggable = false;
        b.append(img);
      } else {
        const ph = document.createElement("div");
        ph.className = "rd-tl-noimg";
        ph.style.height = size + "px";
        b.append(ph);
      }
      const num = document.createElement("span");
      num.className = "rd-tl-num";
      // ● pinned, ■ locked (characters every system font has; no emoji font needed).
      num.textContent = (pinned.has(i) ? "● " : "") + (b.classList.contains("rd-tl-locked") ? "■ " : "") + i;
      b.append(num);
      b.addEventListener("click", () => select(i));
      beatsRow.append(b);
    }
    caption.textContent = model.get("caption");
  }

  function select(i) {
    model.set("selected", i);
    model.save_changes();
  }

  // A click on the waveform selects the nearest beat.
  canvas.addEventListener("click", (ev) => {
    const times = model.get("beat_times");
    if (!times.length) return;
    const t = (ev.offsetX) / model.get("px_per_s");
    let best = 0;
    for (let i = 1; i < times.length; i++) if (Math.abs(times[i] - t) < Math.abs(times[best] - t)) best = i;
    select(best);
  });

  function redraw() { setColors(el, colors()); drawWave(); drawBeats(); }
  redraw();
  for (const name of ["colors", "duration", "waveform", "beat_times", "labels", "thumbs", "pinned",
                      "locked", "selected", "dirty", "px_per_s", "thumb_px", "caption"]) {
    model.on("change:" + name, redraw);
  }
  // Keep the selected beat in view.
  model.on("change:selected", () => {
    const i = model.get("selected"), times = model.get("beat_times");
    if (i >= 0 && i < times.length) {
      const left = x(times[i]) - scroller.clientWidth / 2;
      if (x(times[i]) < scroller.scrollLeft || x(times[i]) > scroller.scrollLeft + scroller.clientWidth)
        scroller.scrollLeft = Math.max(0, left);
    }
  });
}

export default { render };
