// metatamp plan viewer: a small WebGL renderer (depth buffer, Lambert
// lighting, id-colour picking), no third-party code. The page's data
// (meshes, sampled body poses, steps, failed attempts, tables, the goal
// state) is the JSON in #data, written by metatamp::view. URL:
// ?t=SECONDS opens paused at that time, ?attempt=K opens failed attempt K
// (1-based, in the page's list order), ?select=NAME selects a body,
// ?pick=X,Y selects the body drawn at canvas pixel (X, Y),
// ?webgl=1 forces WebGL 1 and ?webgl=0 the text-only fallback. The text
// (steps, failed attempts, timeline, bodies) is built before WebGL is asked
// for, so a browser without it still lists everything.
(function () {
  "use strict";
  var statusEl = document.getElementById("status");
  function setStatus(state, text) {
    statusEl.setAttribute("data-state", state);
    statusEl.textContent = text;
  }
  window.addEventListener("error", function (e) {
    setStatus("error", "error: " + (e.message || e));
  });

  function fail(e) {
    setStatus("error", "error: " + (e && e.message ? e.message : e));
  }
  // Inflate's tables (RFC 1951, 3.2.5 and 3.2.7), before the start below uses them.
  var LBASE = [3, 4, 5, 6, 7, 8, 9, 10, 11, 13, 15, 17, 19, 23, 27, 31, 35, 43, 51, 59, 67, 83, 99, 115, 131, 163, 195, 227, 258];
  var LEXT = [0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3, 4, 4, 4, 4, 5, 5, 5, 5, 0];
  var DBASE = [1, 2, 3, 4, 5, 7, 9, 13, 17, 25, 33, 49, 65, 97, 129, 193, 257, 385, 513, 769, 1025, 1537, 2049, 3073, 4097, 6145, 8193, 12289, 16385, 24577];
  var DEXT = [0, 0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7, 8, 8, 9, 9, 10, 10, 11, 11, 12, 12, 13, 13];
  var ORDER = [16, 17, 18, 0, 8, 7, 9, 6, 10, 5, 11, 4, 12, 3, 13, 2, 14, 1, 15];
  // The binary data (meshes, poses) is one zlib stream: inflate it, then
  // start. Synchronously, with our own inflate below: the page is drawn
  // before load ends (headless screenshots see it), in any browser.
  try {
    var D = JSON.parse(document.getElementById("data").textContent);
    var buf = inflate(new Uint8Array(b64(D.blob)), D.blobBytes).buffer;
    main(D, buf);
  } catch (e) {
    fail(e);
    throw e;
  }

  // --- inflate (RFC 1950/1951), after Mark Adler's puff -----------------------
  function inflate(src, outLen) {
    if (src.length < 6 || (src[0] & 15) !== 8 || ((src[0] << 8) | src[1]) % 31 !== 0 || (src[1] & 32))
      throw new Error("the page's data is not a zlib stream");
    var out = new Uint8Array(outLen), op = 0, pos = 2, bitbuf = 0, bitcnt = 0;
    function bits(n) {
      while (bitcnt < n) {
        if (pos >= src.length) throw new Error("the page's data is truncated");
        bitbuf |= src[pos++] << bitcnt;
        bitcnt += 8;
      }
      var v = bitbuf & ((1 << n) - 1);
      bitbuf >>>= n;
      bitcnt -= n;
      return v;
    }
    // Canonical Huffman code from code lengths: counts per length, symbols by code.
    function build(lengths, n) {
      var count = new Int16Array(16), offs = new Int16Array(16), symbol = new Int16Array(n);
      for (var s = 0; s < n; s++) count[lengths[s]]++;
      for (var l = 1; l < 15; l++) offs[l + 1] = offs[l] + count[l];
      for (s = 0; s < n; s++) if (lengths[s]) symbol[offs[lengths[s]]++] = s;
      return { count: count, symbol: symbol };
    }
    function decode(h) {
      var code = 0, first = 0, index = 0;
      for (var len = 1; len < 16; len++) {
        code |= bits(1);
        var c = h.count[len];
        if (code - c < first) return h.symbol[index + (code - first)];
        index += c; first += c; first <<= 1; code <<= 1;
      }
      throw new Error("the page's data has a bad Huffman code");
    }
    function codes(lencode, distcode) {
      for (;;) {
        var sym = decode(lencode);
        if (sym < 256) {
          if (op >= outLen) throw new Error("the page's data inflates too long");
          out[op++] = sym;
        } else if (sym === 256) {
          return;
        } else {
          sym -= 257;
          if (sym >= 29) throw new Error("the page's data has a bad length code");
          var len = LBASE[sym] + bits(LEXT[sym]);
          var ds = decode(distcode);
          if (ds >= 30) throw new Error("the page's data has a bad distance code");
          var dist = DBASE[ds] + bits(DEXT[ds]);
          if (dist > op || op + len > outLen) throw new Error("the page's data has a bad back-reference");
          for (var k = 0; k < len; k++, op++) out[op] = out[op - dist];
        }
      }
    }
    var fixedLen = null, fixedDist = null, last;
    do {
      last = bits(1);
      var type = bits(2);
      if (type === 0) {
        bitbuf = 0; bitcnt = 0; // stored: byte aligned
        if (pos + 4 > src.length) throw new Error("the page's data is truncated");
        var n = src[pos] | (src[pos + 1] << 8);
        if ((n ^ 0xffff) !== (src[pos + 2] | (src[pos + 3] << 8))) throw new Error("the page's data has a bad stored block");
        pos += 4;
        if (pos + n > src.length || op + n > outLen) throw new Error("the page's data is truncated");
        out.set(src.subarray(pos, pos + n), op);
        pos += n; op += n;
      } else if (type === 1) {
        if (!fixedLen) {
          var l = new Uint8Array(288), d = new Uint8Array(30);
          for (var i = 0; i < 288; i++) l[i] = i < 144 ? 8 : i < 256 ? 9 : i < 280 ? 7 : 8;
          for (i = 0; i < 30; i++) d[i] = 5;
          fixedLen = build(l, 288); fixedDist = build(d, 30);
        }
        codes(fixedLen, fixedDist);
      } else if (type === 2) {
        var nlen = bits(5) + 257, ndist = bits(5) + 1, ncode = bits(4) + 4;
        if (nlen > 286 || ndist > 30) throw new Error("the page's data has bad code counts");
        var cl = new Uint8Array(19);
        for (i = 0; i < ncode; i++) cl[ORDER[i]] = bits(3);
        var clcode = build(cl, 19), all = new Uint8Array(nlen + ndist), at = 0;
        while (at < nlen + ndist) {
          var sym = decode(clcode);
          if (sym < 16) { all[at++] = sym; continue; }
          var val = 0, rep;
          if (sym === 16) {
            if (at === 0) throw new Error("the page's data repeats no length");
            val = all[at - 1]; rep = 3 + bits(2);
          } else if (sym === 17) rep = 3 + bits(3);
          else rep = 11 + bits(7);
          if (at + rep > nlen + ndist) throw new Error("the page's data has too many lengths");
          while (rep--) all[at++] = val;
        }
        codes(build(all.subarray(0, nlen), nlen), build(all.subarray(nlen), ndist));
      } else {
        throw new Error("the page's data has a bad block type");
      }
    } while (!last);
    if (op !== outLen) throw new Error("the page's data inflated to " + op + " bytes, expected " + outLen);
    return out;
  }

  function b64(s) {
    var bin = atob(s);
    var out = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
    return out.buffer;
  }

  // --- 4x4 matrices, column-major ---------------------------------------
  function perspective(fovy, aspect, n, f) {
    var t = 1 / Math.tan(fovy / 2);
    return new Float32Array([t / aspect, 0, 0, 0, 0, t, 0, 0, 0, 0, (f + n) / (n - f), -1, 0, 0, 2 * f * n / (n - f), 0]);
  }
  function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
  function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
  function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
  function norm(a) { var l = Math.sqrt(dot(a, a)) || 1; return [a[0] / l, a[1] / l, a[2] / l]; }
  function lookAt(eye, c, up) {
    var z = norm(sub(eye, c)), x = norm(cross(up, z)), y = cross(z, x);
    return new Float32Array([x[0], y[0], z[0], 0, x[1], y[1], z[1], 0, x[2], y[2], z[2], 0, -dot(x, eye), -dot(y, eye), -dot(z, eye), 1]);
  }
  function mul(a, b) {
    var o = new Float32Array(16);
    for (var c = 0; c < 4; c++)
      for (var r = 0; r < 4; r++) {
        var s = 0;
        for (var k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
        o[c * 4 + r] = s;
      }
    return o;
  }
  // Pose [x, y, z, qx, qy, qz, qw] (quaternion need not be unit) to a matrix.
  function poseMatrix(p, o, out) {
    var x = p[o + 3], y = p[o + 4], z = p[o + 5], w = p[o + 6];
    var l = Math.sqrt(x * x + y * y + z * z + w * w) || 1;
    x /= l; y /= l; z /= l; w /= l;
    out[0] = 1 - 2 * (y * y + z * z); out[1] = 2 * (x * y + z * w); out[2] = 2 * (x * z - y * w); out[3] = 0;
    out[4] = 2 * (x * y - z * w); out[5] = 1 - 2 * (x * x + z * z); out[6] = 2 * (y * z + x * w); out[7] = 0;
    out[8] = 2 * (x * z + y * w); out[9] = 2 * (y * z - x * w); out[10] = 1 - 2 * (x * x + y * y); out[11] = 0;
    out[12] = p[o]; out[13] = p[o + 1]; out[14] = p[o + 2]; out[15] = 1;
  }

  function main(D, buf) {
    // A section [offset, length] of the inflated data as a typed array.
    function view(Type, sec) { return new Type(buf, sec[0], sec[1] / Type.BYTES_PER_ELEMENT); }
    function el(tag, cls, text) {
      var e = document.createElement(tag);
      if (cls) e.className = cls;
      if (text !== undefined) e.textContent = text;
      return e;
    }
    var canvas = document.getElementById("view"), overlay = document.getElementById("overlay");
    var q = new URLSearchParams(window.location.search);
    // What the 3-D view shows for each kind of failed attempt.
    var KIND_HINT = { collision: "the arm at the end pose, the colliding bodies in red", ik: "the arm before the step; the triad and ball: the tool pose no IK solution reaches",
      motion: "the arm at the start configuration, the goal configuration translucent blue, bodies blamed in red",
      effect: "the state after the step, the object in orange; the triad and ball: the tool pose θ asked for", apply: "the state the step started from (or reached)", script: "the state the step started from" };
    var KIND_COLOR = { collision: "#d9534f", ik: "#8e44ad", motion: "#2e86c1", effect: "#e08e0b", apply: "#7f8c8d", script: "#34495e" };
    var shortName = function (b) { return b.name.replace(/^(link|table|object) /, ""); };
    var all = D.bodies.concat(D.extras || []), nb = D.bodies.length, na = all.length;
    var show = { grid: true, regions: true, ghost: !!D.ghost, trail: D.duration > 0, labels: true };
    var hidden = {};

    // --- poses (plain arrays: no WebGL needed) ----------------------------------
    var dyn = D.dynamic, nd = dyn.length;
    // Poses: i16 differences from the previous frame, low-byte plane then high-byte plane.
    var nv = D.frames * nd * 7, stride = nd * 7;
    if (D.framePoses[1] !== 2 * nv) throw new Error("pose table has " + D.framePoses[1] + " bytes, expected " + 2 * nv);
    var planes = view(Uint8Array, D.framePoses), frames = new Int16Array(nv);
    for (var v = 0; v < nv; v++) frames[v] = (v >= stride ? frames[v - stride] : 0) + (planes[v] | (planes[nv + v] << 8));
    var pose = new Float32Array(na * 7);
    all.forEach(function (b, i) { if (b.pose) for (var k = 0; k < 7; k++) pose[i * 7 + k] = b.pose[k]; });
    function frameTime(k) { return Math.min(k / D.fps, D.duration); }
    function posesAt(t) {
      var f = Math.max(0, Math.min(D.frames - 1, Math.floor(t * D.fps)));
      var g = Math.min(f + 1, D.frames - 1);
      var t0 = frameTime(f), t1 = frameTime(g);
      var a = t1 > t0 ? Math.max(0, Math.min(1, (t - t0) / (t1 - t0))) : 0;
      for (var d = 0; d < nd; d++) {
        var o = (f * nd + d) * 7, p = (g * nd + d) * 7, out = dyn[d] * 7;
        for (var k = 0; k < 7; k++) {
          var s = k < 3 ? D.posScale : 1 / 32767;
          pose[out + k] = s * (frames[o + k] + a * (frames[p + k] - frames[o + k]));
        }
      }
    }
    function setDynamic(arr, into) {
      for (var d = 0; d < nd; d++) for (var k = 0; k < 7; k++) into[dyn[d] * 7 + k] = arr[d][k];
    }
    // A failed attempt's state s (i16 in the binary data) into a pose array.
    var AS = D.attemptStates && D.attemptStates.sec[1] ? view(Int16Array, D.attemptStates.sec) : null;
    function setState(s, into) {
      for (var d = 0; d < nd; d++) for (var k = 0; k < 7; k++) into[dyn[d] * 7 + k] = AS[(s * nd + d) * 7 + k] * (k < 3 ? D.attemptStates.scale : 1 / 32767);
    }

    // --- text: info, steps, failed attempts, bodies (also without WebGL) ---------
    var slider = document.getElementById("slider"), timeEl = document.getElementById("time"), playBtn = document.getElementById("play");
    var stepsEl = document.getElementById("steps"), attemptsEl = document.getElementById("attempts"), bodiesEl = document.getElementById("bodies");
    var infoEl = document.getElementById("info");
    infoEl.appendChild(el("div", "", "task " + D.problem.task + ", " + D.problem.objects + " objects, seed " + D.problem.seed +
      " | " + D.steps.length + " steps, " + D.duration.toFixed(1) + " s of plan time"));
    infoEl.appendChild(el("div", "help", "drag: orbit, shift/right-drag: pan, wheel: zoom, double-click: reset view, click: name a body, space: play"));
    var pickedEl = el("div", "picked", ""); infoEl.appendChild(pickedEl);
    var caption = el("div", "", ""); caption.id = "caption"; caption.hidden = true; overlay.appendChild(caption);
    var stepItems = D.steps.map(function (s) {
      var li = el("li");
      li.appendChild(el("b", "", s.op + " " + s.args));
      li.appendChild(el("span", "label", " " + s.label));
      // θ by the operator's own parameter names (bare values where none are declared).
      var named = s.theta.map(function (x, k) { return (s.names && s.names[k] ? s.names[k] + " " : "") + x.toFixed(3); });
      li.appendChild(el("div", "theta", "θ: " + named.join(", ") + "  t = " + s.t.toFixed(2) + " s"));
      li.addEventListener("click", function () { pause(); setTime(s.t); });
      stepsEl.appendChild(li);
      return li;
    });
    if (!D.steps.length) stepsEl.appendChild(el("li", "", "no plan: the initial state is shown"));

    // Failed attempts: a list per kind ("K of N shown"), in search order.
    var attemptItems = [], ticks = [];
    var nShown = D.attempts.length, nTotal = D.attemptsTotal || 0;
    var countText = nShown + " of " + nTotal + " failed attempts shown" + (nShown < nTotal ? " (at most 60 of each kind)" : "");
    var kinds = (D.attemptKinds || []).filter(function (k) { return k.total > 0; });
    if (!D.attemptsGiven) {
      document.getElementById("attempts-title").style.display = "none";
    } else {
      var cnt = el("div", "count", countText); cnt.id = "attempts-count"; attemptsEl.appendChild(cnt);
      if (!nTotal) attemptsEl.appendChild(el("div", "", "none: the search recorded no failed attempt"));
      kinds.forEach(function (k) {
        var h = el("h3", "kind", ""); h.appendChild(el("span", "swatch", "")).style.background = KIND_COLOR[k.kind];
        h.appendChild(document.createTextNode(k.title + ": " + k.shown + " of " + k.total + " shown"));
        attemptsEl.appendChild(h);
        var ol = el("ol"); ol.setAttribute("data-kind", k.kind); attemptsEl.appendChild(ol);
        D.attempts.forEach(function (at, i) {
          if (at.kind !== k.kind) return;
          var li = el("li", "", "");
          li.appendChild(el("span", "n", "#" + at.n + " "));
          li.appendChild(document.createTextNode(at.text));
          li.addEventListener("click", function () { showAttempt(i); });
          ol.appendChild(li);
          attemptItems[i] = li;
        });
      });
    }
    // The timeline: one lane per kind, attempts placed by search order.
    var tl = document.getElementById("timeline");
    if (D.attemptsGiven && nTotal) {
      tl.hidden = false;
      var head = el("div", "tl-head", ""); head.appendChild(el("b", "", "Failed attempts in search order: ")); 
      var tc = el("span", "", countText); tc.id = "tl-count"; head.appendChild(tc);
      tl.appendChild(head);
      kinds.forEach(function (k) {
        var lane = el("div", "lane", ""), name = el("span", "lane-name", k.title + " (" + k.shown + "/" + k.total + ")");
        name.style.color = KIND_COLOR[k.kind];
        var track = el("div", "track", "");
        lane.appendChild(name); lane.appendChild(track); tl.appendChild(lane);
        D.attempts.forEach(function (at, i) {
          if (at.kind !== k.kind) return;
          var t = el("span", "tick", "");
          t.style.left = (100 * (at.n - 1) / Math.max(1, nTotal - 1)) + "%";
          t.style.background = KIND_COLOR[k.kind];
          t.title = "#" + at.n + " " + at.text;
          t.addEventListener("click", function () { showAttempt(i); });
          track.appendChild(t);
          ticks[i] = t;
        });
      });
    }

    // The body tree: groups with visibility toggles; a name selects the body.
    var rows = [], sel = -1, treeToggles = [];
    function toggle(label, checked, onChange) {
      var l = el("label", "toggle", ""), cb = el("input", "", "");
      cb.type = "checkbox"; cb.checked = checked;
      cb.addEventListener("change", function () { onChange(cb.checked); redraw(); });
      l.appendChild(cb); l.appendChild(document.createTextNode(" " + label));
      treeToggles.push(cb);
      return { label: l, box: cb };
    }
    function bodyRow(i, extra) {
      var b = all[i], row = el("div", "body", "");
      var t = toggle("", true, function (on) { hidden[i] = !on; });
      row.appendChild(t.label);
      var nm = el("span", "name", shortName(b)); row.appendChild(nm);
      if (extra) row.appendChild(el("span", "kind", " " + extra));
      nm.addEventListener("click", function () { select(sel === i ? -1 : i); });
      row.setAttribute("data-body", b.name);
      rows[i] = { row: row, box: t.box };
      return row;
    }
    function group(title, indices, extra, open) {
      var det = el("details", "group", ""); det.open = open;
      var sum = el("summary", "", "");
      var t = toggle(title + " (" + indices.length + ")", true, function (on) {
        indices.forEach(function (i) { hidden[i] = !on; rows[i].box.checked = on; });
      });
      sum.appendChild(t.label); det.appendChild(sum);
      indices.forEach(function (i) { det.appendChild(bodyRow(i, extra && extra(i))); });
      bodiesEl.appendChild(det);
    }
    function indicesOf(kind) { var r = []; all.forEach(function (b, i) { if (b.kind === kind) r.push(i); }); return r; }
    var goalOf = {};
    (D.tables || []).forEach(function (t) { goalOf[t.name] = t.goal; });
    group("Robot " + (D.robotName || ""), indicesOf("link"), null, false);
    group("Tables", indicesOf("table"), function (i) { return goalOf[shortName(all[i])] ? "goal region" : ""; }, true);
    group("Fixed bodies", indicesOf("body"), null, true);
    group("Objects", indicesOf("object"), function (i) { return all[i].type || ""; }, true);
    group("Scene", indicesOf("scene"), null, true);
    var ov = el("div", "group overlays", "");
    [["grid", "floor grid and axes"], ["regions", "table surfaces, goal regions"], ["ghost", "goal state (ghost)"], ["trail", "end-effector trail"], ["labels", "labels"]].forEach(function (o) {
      if (o[0] === "ghost" && !D.ghost) return;
      ov.appendChild(toggle(o[1], show[o[0]], function (on) { show[o[0]] = on; }).label);
    });
    bodiesEl.appendChild(ov);
    function select(i) {
      sel = i;
      rows.forEach(function (r, k) { if (r) r.row.className = k === i ? "body cur" : "body"; });
      pickedEl.textContent = i >= 0 ? "selected: " + all[i].name + (all[i].type ? " (" + all[i].type + ")" : "") : "";
      redraw();
    }

    // --- WebGL (or the text-only fallback) ----------------------------------------
    var opts = { antialias: true, depth: true, preserveDrawingBuffer: true };
    // ?webgl=1 forces WebGL 1 (to check that path on a WebGL 2 browser), ?webgl=0 none.
    var gl = null;
    if (q.get("webgl") !== "0") {
      try {
        gl = (q.get("webgl") === "1" ? null : canvas.getContext("webgl2", opts)) ||
          canvas.getContext("webgl", opts) || canvas.getContext("experimental-webgl", opts);
      } catch (e) { gl = null; }
    }
    var R = gl ? renderer() : null;
    if (!gl) {
      document.body.classList.add("nogl");
      var box = document.getElementById("nogl");
      box.hidden = false;
      box.appendChild(el("h2", "", "No WebGL: the 3-D view is off"));
      box.appendChild(el("p", "", "This browser offers no WebGL context, so the plan is not drawn. The plan's " + D.steps.length +
        " steps and the search's failed attempts (" + countText + ") are listed as text; the time bar and the lists still work."));
      // The failures move into the space the 3-D view leaves.
      box.appendChild(tl);
      box.appendChild(document.getElementById("attempts-title"));
      box.appendChild(attemptsEl);
      setStatus("nowebgl", "no WebGL: text only (" + D.steps.length + " steps, " + nShown + " failed attempts listed)");
    }

    function renderer() {
      var webgl2 = typeof WebGL2RenderingContext !== "undefined" && gl instanceof WebGL2RenderingContext;
      var uintExt = webgl2 || !!gl.getExtension("OES_element_index_uint");
      // uBias moves a body towards the eye by a millimetre or two: adjacent
      // robot links share joint spheres of the same radius, tessellated in
      // different frames, which would otherwise z-fight into a speckle.
      var vs = "attribute vec3 aPos; attribute vec3 aNrm; uniform mat4 uModel; uniform mat4 uView; uniform mat4 uProj; uniform float uBias;" +
        "varying vec3 vN; varying vec3 vW;" +
        "void main() { vec4 w = uModel * vec4(aPos, 1.0); vW = w.xyz; vN = (uModel * vec4(aNrm, 0.0)).xyz;" +
        " vec4 e = uView * w; e.z += uBias; gl_Position = uProj * e; }";
      // Two-sided Lambert: a key light from above, a fill from the eye, ambient;
      // uFlat: the colour as is (lines, picking).
      var fs = "precision mediump float; uniform vec3 uColor; uniform vec3 uEye; uniform float uFlat; uniform float uAlpha; varying vec3 vN; varying vec3 vW;" +
        "void main() { if (uFlat > 0.5) { gl_FragColor = vec4(uColor, uAlpha); return; }" +
        " vec3 n = normalize(vN); vec3 v = normalize(uEye - vW); if (dot(n, v) < 0.0) n = -n;" +
        " float key = max(dot(n, normalize(vec3(0.35, 0.25, 1.0))), 0.0); float fill = max(dot(n, v), 0.0);" +
        " gl_FragColor = vec4(uColor * (0.28 + 0.5 * key + 0.3 * fill), uAlpha); }";
      function shader(type, src) {
        var s = gl.createShader(type);
        gl.shaderSource(s, src);
        gl.compileShader(s);
        if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error("shader: " + gl.getShaderInfoLog(s));
        return s;
      }
      var prog = gl.createProgram();
      gl.attachShader(prog, shader(gl.VERTEX_SHADER, vs));
      gl.attachShader(prog, shader(gl.FRAGMENT_SHADER, fs));
      gl.linkProgram(prog);
      if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) throw new Error("program: " + gl.getProgramInfoLog(prog));
      gl.useProgram(prog);
      var r = { webgl2: webgl2 };
      ["uModel", "uView", "uProj", "uBias", "uColor", "uEye", "uFlat", "uAlpha"].forEach(function (u) { r[u] = gl.getUniformLocation(prog, u); });
      r.aPos = gl.getAttribLocation(prog, "aPos"); r.aNrm = gl.getAttribLocation(prog, "aNrm");
      gl.enableVertexAttribArray(r.aPos);
      r.meshes = all.map(function (b) {
        var pos = view(Float32Array, b.mesh.p), nrm = view(Int8Array, b.mesh.n);
        var idx = view(b.mesh.wide ? Uint32Array : Uint16Array, b.mesh.i);
        if (b.mesh.wide && !uintExt) throw new Error("body " + b.name + " needs 32-bit indices, which this WebGL lacks");
        var m = { count: idx.length, type: b.mesh.wide ? gl.UNSIGNED_INT : gl.UNSIGNED_SHORT, top: 0 };
        for (var k = 2; k < pos.length; k += 3) m.top = Math.max(m.top, pos[k]);
        m.pos = gl.createBuffer(); gl.bindBuffer(gl.ARRAY_BUFFER, m.pos); gl.bufferData(gl.ARRAY_BUFFER, pos, gl.STATIC_DRAW);
        m.nrm = gl.createBuffer(); gl.bindBuffer(gl.ARRAY_BUFFER, m.nrm); gl.bufferData(gl.ARRAY_BUFFER, nrm, gl.STATIC_DRAW);
        m.idx = gl.createBuffer(); gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, m.idx); gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, idx, gl.STATIC_DRAW);
        return m;
      });
      // World-space line sets: the floor grid, the axes, table outlines, the trail.
      function lines(pts) {
        var b = gl.createBuffer(); gl.bindBuffer(gl.ARRAY_BUFFER, b); gl.bufferData(gl.ARRAY_BUFFER, new Float32Array(pts), gl.STATIC_DRAW);
        return { buf: b, count: pts.length / 3 };
      }
      var z = D.floorZ - 0.0005, h = D.floorHalf, minor = [], major = [];
      for (var k = -Math.floor(h / 0.1); k <= Math.floor(h / 0.1); k++) {
        var x = k * 0.1, into = k % 5 === 0 ? major : minor;
        into.push(x, -h, z, x, h, z, -h, x, z, h, x, z);
      }
      r.gridMinor = lines(minor); r.gridMajor = lines(major);
      var L = 0.3;
      r.axes = [lines([0, 0, z, L, 0, z]), lines([0, 0, z, 0, L, z]), lines([0, 0, z, 0, 0, z + L])];
      r.axisEnds = [[L, 0, z], [0, L, z], [0, 0, z + L]];
      var m4 = new Float32Array(16);
      // A rectangle on a top (a table's, or a declared region's), `lift` m above it.
      function rect(t, lift) {
        poseMatrix(t.pose, 0, m4);
        function at(u, v) { return [m4[0] * u + m4[4] * v + m4[8] * lift + m4[12], m4[1] * u + m4[5] * v + m4[9] * lift + m4[13], m4[2] * u + m4[6] * v + m4[10] * lift + m4[14]]; }
        var c = [at(-t.half[0], -t.half[1]), at(t.half[0], -t.half[1]), at(t.half[0], t.half[1]), at(-t.half[0], t.half[1])];
        var out = [], fill = [];
        for (var i = 0; i < 4; i++) out = out.concat(c[i], c[(i + 1) % 4]);
        fill = fill.concat(c[0], c[1], c[2], c[0], c[2], c[3]);
        return { t: t, outline: lines(out), fill: lines(fill), centre: [t.pose[0], t.pose[1], t.pose[2]] };
      }
      r.tables = (D.tables || []).map(function (t) { return rect(t, 0.002); });
      // The domain's regions (`region(..)` in its script), just above the tables' outlines.
      r.regions = (D.regions || []).map(function (t) { return rect(t, 0.003); });
      // The end effector's path over the whole plan.
      var ee = dyn.indexOf(D.ee), trail = [];
      if (ee >= 0) for (var f = 0; f < D.frames; f++) { var o = (f * nd + ee) * 7; trail.push(frames[o] * D.posScale, frames[o + 1] * D.posScale, frames[o + 2] * D.posScale); }
      r.trail = lines(trail);
      r.triad = gl.createBuffer();
      r.pick = null;
      return r;
    }

    // --- camera --------------------------------------------------------------
    function num(k, d) { var v = parseFloat(q.get(k)); return isFinite(v) ? v : d; }
    // Default: from above and behind the robot, both tables in sight.
    var cam = { yaw: num("yaw", D.view.yaw), pitch: num("pitch", D.view.pitch), dist: num("dist", D.view.distance), center: D.view.center.slice() };
    var home = { yaw: cam.yaw, pitch: cam.pitch, dist: cam.dist, center: D.view.center.slice() };
    function eyeOf() {
      var cp = Math.cos(cam.pitch), c = cam.center;
      return [c[0] + cam.dist * cp * Math.cos(cam.yaw), c[1] + cam.dist * cp * Math.sin(cam.yaw), c[2] + cam.dist * Math.sin(cam.pitch)];
    }

    // --- state and drawing ---------------------------------------------------
    var time = 0, playing = false, attempt = -1, red = {}, mark = {};
    var model = new Float32Array(16), ident = new Float32Array([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]);
    var goalPose = new Float32Array(na * 7), ghostPose = new Float32Array(na * 7), markerPose = new Float32Array(na * 7);
    var firstDraw = true, vp = null, W = 1, H = 1;
    function useMesh(m) {
      gl.enableVertexAttribArray(R.aNrm);
      gl.bindBuffer(gl.ARRAY_BUFFER, m.pos); gl.vertexAttribPointer(R.aPos, 3, gl.FLOAT, false, 0, 0);
      gl.bindBuffer(gl.ARRAY_BUFFER, m.nrm); gl.vertexAttribPointer(R.aNrm, 3, gl.BYTE, true, 0, 0);
      gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, m.idx);
    }
    function drawBody(i, poses, col, alpha, flat) {
      var m = R.meshes[i];
      if (!m.count) return;
      poseMatrix(poses, i * 7, model);
      gl.uniformMatrix4fv(R.uModel, false, model);
      gl.uniform3f(R.uColor, col[0], col[1], col[2]);
      gl.uniform1f(R.uAlpha, alpha);
      gl.uniform1f(R.uFlat, flat ? 1 : 0);
      gl.uniform1f(R.uBias, all[i].bias || 0);
      useMesh(m);
      gl.drawElements(gl.TRIANGLES, m.count, m.type, 0);
    }
    function drawLines(ls, col, alpha, mode, count) {
      gl.disableVertexAttribArray(R.aNrm); gl.vertexAttrib3f(R.aNrm, 0, 0, 1);
      gl.uniformMatrix4fv(R.uModel, false, ident);
      gl.uniform3f(R.uColor, col[0], col[1], col[2]);
      gl.uniform1f(R.uAlpha, alpha); gl.uniform1f(R.uFlat, 1); gl.uniform1f(R.uBias, 0);
      gl.bindBuffer(gl.ARRAY_BUFFER, ls.buf); gl.vertexAttribPointer(R.aPos, 3, gl.FLOAT, false, 0, 0);
      gl.drawArrays(mode === undefined ? gl.LINES : mode, 0, count === undefined ? ls.count : count);
    }
    function setCamera(w, h) {
      var eye = eyeOf();
      var V = lookAt(eye, cam.center, [0, 0, 1]), P = perspective(0.7, w / h, 0.05, 60);
      gl.uniformMatrix4fv(R.uView, false, V);
      gl.uniformMatrix4fv(R.uProj, false, P);
      gl.uniform3f(R.uEye, eye[0], eye[1], eye[2]);
      vp = mul(P, V);
    }
    function colourOf(i) {
      var col = all[i].color;
      if (red[i]) col = [0.92, 0.1, 0.1];
      else if (mark[i]) col = [1.0, 0.6, 0.05];
      if (i === sel) col = [0.5 * col[0] + 0.5, 0.5 * col[1] + 0.45, 0.5 * col[2]];
      return col;
    }
    function isLink(i) { return all[i].kind === "link"; }
    function draw() {
      if (!gl) { labelsOff(); return; }
      var dpr = window.devicePixelRatio || 1;
      var w = Math.max(1, Math.round(canvas.clientWidth * dpr)), h = Math.max(1, Math.round(canvas.clientHeight * dpr));
      if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
      W = w; H = h;
      gl.bindFramebuffer(gl.FRAMEBUFFER, null);
      gl.viewport(0, 0, w, h);
      gl.clearColor(0.93, 0.95, 0.98, 1);
      gl.enable(gl.DEPTH_TEST);
      gl.disable(gl.BLEND);
      gl.depthMask(true);
      gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
      setCamera(w, h);
      var i;
      for (i = 0; i < na; i++) if (!hidden[i] && all[i].kind !== "marker") drawBody(i, pose, colourOf(i), 1, false);
      if (show.grid && !hidden[nb - 1]) {
        drawLines(R.gridMinor, [0.74, 0.75, 0.77], 1);
        drawLines(R.gridMajor, [0.5, 0.52, 0.56], 1);
      }
      if (show.regions) R.tables.forEach(function (t) { drawLines(t.outline, t.t.goal ? [0.05, 0.55, 0.2] : [0.3, 0.3, 0.3], 1); });
      if (show.regions) R.regions.forEach(function (t) { drawLines(t.outline, [0.85, 0.5, 0.05], 1); });
      // Translucent: goal regions, the goal state's ghost, a motion's goal configuration.
      gl.enable(gl.BLEND);
      gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
      gl.depthMask(false);
      if (show.regions) R.tables.forEach(function (t) { if (t.t.goal) drawLines(t.fill, [0.2, 0.8, 0.35], 0.35, gl.TRIANGLES); });
      if (show.regions) R.regions.forEach(function (t, k) { drawLines(t.fill, k % 2 ? [0.95, 0.7, 0.2] : [0.95, 0.55, 0.1], 0.18, gl.TRIANGLES); });
      if (attempt < 0 && show.ghost && D.ghost) {
        for (i = 0; i < na; i++) if (all[i].kind === "object" && !hidden[i]) drawBody(i, ghostPose, all[i].color, 0.3, false);
      }
      var at = attempt >= 0 ? D.attempts[attempt] : null;
      if (at && at.gs !== undefined) for (i = 0; i < na; i++) if (isLink(i) && !hidden[i]) drawBody(i, goalPose, [0.25, 0.55, 0.95], 0.35, false);
      if (show.trail && attempt < 0 && R.trail.count > 1) {
        var fNow = Math.max(1, Math.min(D.frames, Math.round(time * D.fps) + 1));
        drawLines(R.trail, [0.85, 0.3, 0.75], 0.35, gl.LINE_STRIP);
        drawLines(R.trail, [0.75, 0.1, 0.65], 1, gl.LINE_STRIP, fNow);
      }
      gl.depthMask(true);
      gl.disable(gl.BLEND);
      // Always on top: the axes and an attempt's target tool pose.
      gl.disable(gl.DEPTH_TEST);
      if (show.grid) {
        drawLines(R.axes[0], [0.9, 0.3, 0.3], 1); drawLines(R.axes[1], [0.2, 0.7, 0.2], 1); drawLines(R.axes[2], [0.2, 0.35, 0.95], 1);
      }
      if (at && at.target) {
        var mk = all.length - 1;
        if (all[mk].kind === "marker") { for (var k = 0; k < 7; k++) markerPose[mk * 7 + k] = at.target[k]; drawBody(mk, markerPose, [0.1, 0.1, 0.1], 1, false); }
        poseMatrix(at.target, 0, model);
        var o = [model[12], model[13], model[14]], s = 0.1, tri = [];
        for (var ax = 0; ax < 3; ax++) tri.push(o[0], o[1], o[2], o[0] + s * model[4 * ax], o[1] + s * model[4 * ax + 1], o[2] + s * model[4 * ax + 2]);
        // The approach axis (tool z) drawn long, back from the target: where the hand comes from.
        tri.push(o[0], o[1], o[2], o[0] - 0.25 * model[8], o[1] - 0.25 * model[9], o[2] - 0.25 * model[10]);
        gl.bindBuffer(gl.ARRAY_BUFFER, R.triad); gl.bufferData(gl.ARRAY_BUFFER, new Float32Array(tri), gl.DYNAMIC_DRAW);
        [[0.9, 0.3, 0.3], [0.2, 0.7, 0.2], [0.2, 0.35, 0.95], [0.1, 0.1, 0.1]].forEach(function (c, k) {
          gl.bindBuffer(gl.ARRAY_BUFFER, R.triad);
          gl.disableVertexAttribArray(R.aNrm); gl.vertexAttrib3f(R.aNrm, 0, 0, 1);
          gl.uniformMatrix4fv(R.uModel, false, ident);
          gl.uniform3f(R.uColor, c[0], c[1], c[2]); gl.uniform1f(R.uAlpha, 1); gl.uniform1f(R.uFlat, 1);
          gl.vertexAttribPointer(R.aPos, 3, gl.FLOAT, false, 0, 0);
          gl.drawArrays(gl.LINES, 2 * k, 2);
        });
      }
      gl.enable(gl.DEPTH_TEST);
      placeLabels(at);
      if (firstDraw) {
        firstDraw = false;
        var err = gl.getError();
        if (err !== gl.NO_ERROR) throw new Error("WebGL error " + err + " while drawing");
        setStatus("ok", "ok (" + (R.webgl2 ? "WebGL 2" : "WebGL 1") + ", " + nb + " bodies)");
      }
    }
    // Screen position (CSS px) of a world point, or null behind the eye.
    function project(p) {
      var x = vp[0] * p[0] + vp[4] * p[1] + vp[8] * p[2] + vp[12], y = vp[1] * p[0] + vp[5] * p[1] + vp[9] * p[2] + vp[13];
      var w = vp[3] * p[0] + vp[7] * p[1] + vp[11] * p[2] + vp[15];
      if (w <= 0.01) return null;
      return [(x / w + 1) / 2 * canvas.clientWidth, (1 - y / w) / 2 * canvas.clientHeight];
    }
    var labelsEl = document.getElementById("labels"), labelEls = {};
    function label(key, text, p, cls) {
      var e = labelEls[key];
      if (!e) { e = labelEls[key] = el("span", "lbl " + (cls || ""), text); labelsEl.appendChild(e); }
      var s = p && project(p);
      if (!s || s[0] < 0 || s[1] < 0 || s[0] > canvas.clientWidth || s[1] > canvas.clientHeight) { e.style.display = "none"; return; }
      e.textContent = text;
      e.style.display = "";
      e.style.left = Math.round(s[0]) + "px"; e.style.top = Math.round(s[1]) + "px";
    }
    function labelsOff() { for (var k in labelEls) labelEls[k].style.display = "none"; }
    function placeLabels(at) {
      labelsOff();
      if (!show.labels) return;
      for (var i = 0; i < na; i++) {
        var b = all[i];
        if (hidden[i] || !(b.kind === "object" || b.kind === "table" || b.kind === "body" || (b.kind === "link" && i === 0) || b.name === "pedestal")) continue;
        var top = R.meshes[i].top, p = [pose[i * 7], pose[i * 7 + 1], pose[i * 7 + 2] + (b.kind === "object" ? top + 0.02 : 0.02)];
        var text = b.kind === "link" ? (D.robotName || "robot") : b.kind === "table" ? "table " + shortName(b) + (goalOf[shortName(b)] ? " (goal region)" : "") : shortName(b);
        // Table names on the table's side, below the objects' names.
        if (b.kind === "table") p[2] = pose[i * 7 + 2] - 0.12;
        if (b.name === "pedestal") { p[2] = D.floorZ + 0.05; text = "pedestal"; }
        label("b" + i, text, p, (red[i] ? "red" : "") + (i === sel ? " sel" : "") + " " + b.kind);
      }
      if (show.regions) R.regions.forEach(function (t, k) { label("r" + k, t.t.name, [t.centre[0], t.centre[1], t.centre[2] + 0.004], "region"); });
      if (show.grid) ["x", "y", "z"].forEach(function (a, k) { label("ax" + a, a, R.axisEnds[k], "axis"); });
      if (at && at.target) label("target", "target tool pose", [at.target[0], at.target[1], at.target[2]], "target");
    }
    var pending = false;
    function redraw() {
      if (pending) return;
      pending = true;
      requestAnimationFrame(function () { pending = false; draw(); });
    }

    // --- picking: bodies drawn in id colours off screen ----------------------------
    function pickAt(cx, cy) {
      if (!gl || !vp) return -1;
      var w = W, h = H;
      if (!R.pick || R.pick.w !== w || R.pick.h !== h) {
        var fb = gl.createFramebuffer(), tex = gl.createTexture(), depth = gl.createRenderbuffer();
        gl.bindTexture(gl.TEXTURE_2D, tex);
        gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA, w, h, 0, gl.RGBA, gl.UNSIGNED_BYTE, null);
        gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
        gl.bindRenderbuffer(gl.RENDERBUFFER, depth);
        gl.renderbufferStorage(gl.RENDERBUFFER, gl.DEPTH_COMPONENT16, w, h);
        gl.bindFramebuffer(gl.FRAMEBUFFER, fb);
        gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, tex, 0);
        gl.framebufferRenderbuffer(gl.FRAMEBUFFER, gl.DEPTH_ATTACHMENT, gl.RENDERBUFFER, depth);
        R.pick = { fb: fb, w: w, h: h };
      }
      gl.bindFramebuffer(gl.FRAMEBUFFER, R.pick.fb);
      gl.viewport(0, 0, w, h);
      gl.disable(gl.BLEND);
      gl.enable(gl.DEPTH_TEST);
      gl.clearColor(0, 0, 0, 1);
      gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
      setCamera(w, h);
      for (var i = 0; i < na; i++) if (!hidden[i] && all[i].kind !== "marker") drawBody(i, pose, [((i + 1) & 255) / 255, ((i + 1) >> 8) / 255, 0], 1, true);
      var px = new Uint8Array(4), dpr = window.devicePixelRatio || 1;
      gl.readPixels(Math.round(cx * dpr), Math.round(h - cy * dpr), 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
      gl.bindFramebuffer(gl.FRAMEBUFFER, null);
      var id = px[0] + 256 * px[1] - 1;
      return id >= 0 && id < na ? id : -1;
    }

    // --- time, attempts --------------------------------------------------------
    if (D.ghost) for (var g = 0; g < D.ghost.length; g++) for (var k = 0; k < 7; k++) ghostPose[(nb - D.ghost.length - 1 + g) * 7 + k] = D.ghost[g][k];
    function currentStep(t) {
      var j = -1;
      for (var k = 0; k < D.steps.length; k++) if (D.steps[k].t <= t + 1e-9) j = k;
      return j;
    }
    function clearAttempt() {
      attempt = -1; red = {}; mark = {}; caption.hidden = true;
      attemptItems.forEach(function (li) { if (li) li.className = ""; });
      ticks.forEach(function (t) { if (t) t.className = "tick"; });
    }
    function setTime(t) {
      clearAttempt();
      time = Math.max(0, Math.min(D.duration, t));
      posesAt(time);
      slider.value = D.duration > 0 ? Math.round(1000 * time / D.duration) : 0;
      var j = currentStep(time);
      stepItems.forEach(function (li, k) {
        var cur = k === j;
        if (cur && li.className !== "cur" && li.scrollIntoView) li.scrollIntoView({ block: "nearest" });
        li.className = cur ? "cur" : "";
      });
      timeEl.textContent = "t = " + time.toFixed(2) + " / " + D.duration.toFixed(2) + " s" + (j >= 0 ? ", step " + (j + 1) + "/" + D.steps.length : "");
      redraw();
    }
    function showAttempt(k) {
      pause();
      clearAttempt();
      var at = D.attempts[k];
      attempt = k;
      at.red.forEach(function (b) { red[b] = true; });
      (at.mark || []).forEach(function (b) { mark[b] = true; });
      if (at.poses) setDynamic(at.poses, pose); else if (at.s !== undefined && AS) setState(at.s, pose);
      if (at.gs !== undefined && AS) { goalPose.set(pose); setState(at.gs, goalPose); }
      attemptItems.forEach(function (li, i) { if (li) li.className = i === k ? "cur" : ""; });
      ticks.forEach(function (t, i) { if (t) t.className = i === k ? "tick cur" : "tick"; });
      if (attemptItems[k] && attemptItems[k].scrollIntoView) attemptItems[k].scrollIntoView({ block: "nearest" });
      stepItems.forEach(function (li) { li.className = ""; });
      var kt = (D.attemptKinds || []).filter(function (x) { return x.kind === at.kind; })[0];
      caption.hidden = false;
      caption.textContent = "";
      var tag = el("b", "", (kt ? kt.title : at.kind) + " "); tag.style.color = KIND_COLOR[at.kind]; caption.appendChild(tag);
      caption.appendChild(document.createTextNode("attempt #" + at.n + " of " + nTotal + ", skeleton " + at.skeleton + ", step " + at.step + ": " + at.text.replace(/^skeleton \d+, step \d+: /, "") + " — " + (KIND_HINT[at.kind] || "")));
      timeEl.textContent = "failed attempt #" + at.n + " of " + nTotal + " (" + at.kind + ")";
      redraw();
    }
    var last = 0;
    function tick(now) {
      if (!playing) return;
      var dt = last ? (now - last) / 1000 : 0;
      last = now;
      setTime(time + dt);
      if (time >= D.duration) { pause(); return; }
      requestAnimationFrame(tick);
    }
    function play() {
      if (attempt >= 0 || time >= D.duration) setTime(attempt >= 0 ? time : 0);
      playing = true; last = 0; playBtn.textContent = "Pause";
      requestAnimationFrame(tick);
    }
    function pause() { playing = false; playBtn.textContent = "Play"; }
    playBtn.addEventListener("click", function () { if (playing) pause(); else play(); });
    slider.addEventListener("input", function () { pause(); setTime(D.duration * slider.value / 1000); });
    window.addEventListener("keydown", function (e) {
      if (e.code === "Space" && e.target.tagName !== "INPUT") { e.preventDefault(); if (playing) pause(); else play(); }
    });

    // --- mouse: orbit, pan (shift or right button), zoom, hover and click names ---
    var drag = null, hoverEl = document.getElementById("hover"), hoverAt = null;
    canvas.addEventListener("contextmenu", function (e) { e.preventDefault(); });
    canvas.addEventListener("pointerdown", function (e) {
      drag = { x: e.clientX, y: e.clientY, x0: e.clientX, y0: e.clientY, pan: e.shiftKey || e.button === 2 || e.button === 1 };
      canvas.setPointerCapture(e.pointerId); canvas.classList.add("dragging");
    });
    function local(e) { var r = canvas.getBoundingClientRect(); return [e.clientX - r.left, e.clientY - r.top]; }
    canvas.addEventListener("pointermove", function (e) {
      if (!drag) {
        var p = local(e);
        if (!hoverAt) requestAnimationFrame(function () {
          var i = pickAt(hoverAt[0], hoverAt[1]);
          if (i >= 0) { hoverEl.textContent = all[i].name + (all[i].type ? " (" + all[i].type + ")" : ""); hoverEl.style.display = "block"; hoverEl.style.left = (hoverAt[0] + 12) + "px"; hoverEl.style.top = (hoverAt[1] + 12) + "px"; }
          else hoverEl.style.display = "none";
          hoverAt = null;
        });
        hoverAt = p;
        return;
      }
      var dx = e.clientX - drag.x, dy = e.clientY - drag.y;
      if (drag.pan) {
        // Move the centre in the view plane, as far as the pointer moved at the centre's depth.
        var s = 2 * cam.dist * Math.tan(0.35) / Math.max(1, canvas.clientHeight);
        var cy = Math.cos(cam.yaw), sy = Math.sin(cam.yaw), sp = Math.sin(cam.pitch), cp = Math.cos(cam.pitch);
        var right = [-sy, cy, 0], up = [-sp * cy, -sp * sy, cp];
        for (var k = 0; k < 3; k++) cam.center[k] += s * (-dx * right[k] + dy * up[k]);
      } else {
        cam.yaw -= 0.008 * dx;
        cam.pitch = Math.max(-1.5, Math.min(1.5, cam.pitch + 0.008 * dy));
      }
      drag.x = e.clientX; drag.y = e.clientY;
      redraw();
    });
    function endDrag(e) {
      if (drag && e && e.type === "pointerup" && Math.abs(e.clientX - drag.x0) + Math.abs(e.clientY - drag.y0) < 4) {
        var p = local(e), i = pickAt(p[0], p[1]);
        select(i === sel ? -1 : i);
      }
      drag = null; canvas.classList.remove("dragging");
    }
    canvas.addEventListener("pointerup", endDrag);
    canvas.addEventListener("pointercancel", endDrag);
    canvas.addEventListener("pointerleave", function () { hoverEl.style.display = "none"; });
    canvas.addEventListener("wheel", function (e) {
      e.preventDefault();
      cam.dist = Math.max(0.2, Math.min(30, cam.dist * Math.exp(0.001 * e.deltaY)));
      redraw();
    }, { passive: false });
    canvas.addEventListener("dblclick", function () { cam.yaw = home.yaw; cam.pitch = home.pitch; cam.dist = home.dist; cam.center = home.center.slice(); redraw(); });
    window.addEventListener("resize", redraw);

    // --- start ---------------------------------------------------------------
    var t0 = parseFloat(q.get("t"));
    var ak = parseInt(q.get("attempt"), 10);
    var sb = q.get("select");
    if (sb) all.forEach(function (b, i) { if (b.name === sb || shortName(b) === sb) select(i); });
    if (ak >= 1 && ak <= D.attempts.length) {
      setTime(0);
      showAttempt(ak - 1);
    } else if (isFinite(t0)) {
      setTime(t0);
    } else {
      setTime(0);
      if (D.duration > 0) play();
    }
    // Draw once now too, so that the status is known without waiting for a frame.
    draw();
    // ?pick=X,Y: what a click at canvas pixel (X, Y) names (the browser test's check of picking).
    var pk = (q.get("pick") || "").split(",").map(parseFloat);
    if (pk.length === 2 && isFinite(pk[0]) && isFinite(pk[1])) { select(pickAt(pk[0], pk[1])); draw(); }
  }
})();
