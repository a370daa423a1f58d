"""Labels of the live lab in Brazilian Portuguese and English (the student picks; pt-BR first)."""

from __future__ import annotations

LANGS = {"pt": "Português (BR)", "en": "English"}

_T: dict[str, tuple[str, str]] = {
    # key: (pt-BR, en)
    "title": ("Maglev Lab — levitação magnética digital", "Maglev Lab — digital magnetic levitation"),
    "language": ("Idioma / Language", "Language / Idioma"),
    "tab_lab": ("Laboratório", "Lab"),
    "tab_controller": ("Controlador", "Controller"),
    "tab_reference": ("Referência", "Reference"),
    "tab_disturbance": ("Perturbações", "Disturbances"),
    "tab_plots": ("Gráficos", "Plots"),
    "tab_design": ("Projeto", "Design"),
    "preset": ("Experimento (preset)", "Experiment (preset)"),
    "time": ("Tempo", "Time"),
    "run": ("Rodar", "Run"),
    "pause": ("Pausar", "Pause"),
    "step": ("Passo", "Step"),
    "reset": ("Reiniciar", "Reset"),
    "step_hint": ("Passo: avança um período de amostragem 1/f0 (e pausa)",
                  "Step: advances one sampling period 1/f0 (and pauses)"),
    "time_scale": ("Escala de tempo (câmera lenta → tempo real)", "Time scale (slow motion → real time)"),
    "ref_regulation": ("Este controlador regula a posição em y0 = {y0} mm: não segue uma referência. "
                       "Use as perturbações (vibração da base, massa).",
                       "This controller regulates the position at y0 = {y0} mm: it follows no reference. "
                       "Use the disturbances (base vibration, mass)."),
    "pulse_force": ("Força do toque [mN] (+ para baixo)", "Poke force [mN] (+ downwards)"),
    "pulse_duration": ("Duração do toque [ms]", "Poke length [ms]"),
    "poke": ("Cutucar a esfera", "Poke the sphere"),
    "designed_gains": ("Voltar aos ganhos projetados", "Back to the designed gains"),
    "theorem": ("Teorema", "Theorem"),
    "export": ("Exportar", "Export"),
    "export_seconds": ("Últimos segundos", "Last seconds"),
    "export_csv": ("Baixar CSV", "Download CSV"),
    "export_json": ("Baixar JSON", "Download JSON"),
    "plot_x": ("Posição x e referência x_ref [mm]", "Position x and reference x_ref [mm]"),
    "plot_i": ("Corrente i e i_ref [A]", "Current i and i_ref [A]"),
    "plot_v": ("Tensão v e limites [V]", "Voltage v and limits [V]"),
    "plot_u": ("Sinal de controle u", "Control signal u"),
    "spectrum_signal": ("Espectro do sinal", "Spectrum of signal"),
    "spectrum": ("Espectro de amplitude [dB] (últimos 2 s)", "Amplitude spectrum [dB] (last 2 s)"),
    "bode": ("Bode da malha (ganhos atuais) [dB]", "Loop Bode (current gains) [dB]"),
    "poles": ("Polos de malha fechada", "Closed-loop poles"),
    "step_figures": ("Resposta ao degrau", "Step response"),
    "full": ("O laboratório está cheio ({n} sessões). Tente mais tarde.",
             "The lab is full ({n} sessions). Try again later."),
    "full_browser": ("Este navegador já tem {n} laboratórios abertos. Feche uma aba e recarregue esta página.",
                     "This browser has {n} labs open already. Close a tab and reload this page."),
    "full_address": ("Este endereço já tem {n} laboratórios abertos. Feche uma aba e recarregue esta página.",
                     "This address has {n} labs open already. Close a tab and reload this page."),
    "not_issued": ("Este endereço de laboratório não é válido aqui. Abra o laboratório pela página inicial.",
                   "This lab address is not valid here. Open the lab from the home page."),
    "status": ("Estado", "Status"),
    "tracking": ("seguindo a referência", "tracking"),
    "saturated": ("tensão saturada", "voltage saturated"),
    "off_reference": ("longe da referência", "away from the reference"),
    "on_coil": ("encostada na bobina", "resting on the coil"),
    "fell": ("no fim de curso (caiu)", "at the end of travel (fell)"),
    "diverged": ("divergiu — aperte Reiniciar", "diverged — press Reset"),
    "paused": ("pausado", "paused"),
    "idle_paused": ("pausado por inatividade — aperte Rodar", "paused for inactivity — press Run"),
    "cpu_limited": ("⏱ {pct} do tempo escolhido: estes ajustes pedem mais CPU do que uma sessão pode usar",
                    "⏱ {pct} of the chosen speed: these settings need more CPU than one session may use"),
    "problem": ("Valor recusado", "Value refused"),
    "coil": ("bobina", "coil"),
    "ref_marker": ("referência", "reference"),
    "eq_marker": ("equilíbrio de projeto", "design equilibrium"),
    "design_wait": ("calculando o projeto…", "computing the design…"),
    "design_failed": ("projeto indisponível", "design unavailable"),
    "paper_check": ("Conferência com a fonte (valores impressos × calculados aqui)",
                    "Check against the source (printed × computed here)"),
    "pc_quantity": ("Grandeza", "Quantity"),
    "pc_printed": ("Impresso", "Printed"),
    "pc_ours": ("Nosso", "Ours"),
    "pc_why": ("Qual está certo e por quê", "Which is right and why"),
    "design_concealed": ("Nesta etapa os valores do projeto ficam ocultos: calcule-os você mesmo(a). Eles aparecem na próxima etapa.",
                         "In this step the design's values are hidden: compute them yourself. They appear in the next step."),
    "design_hidden": ("oculto nesta etapa", "hidden in this step"),
    "tab_measure": ("Medições", "Measurements"),
    "measure_wait": ("medindo…", "measuring…"),
    "measure_what": ("Medição", "Measurement"),
    "measure_value": ("Valor", "Value"),
    "window": ("Janela de medição", "Measurement window"),
    "window_from": ("Janela: de t [s]", "Window: from t [s]"),
    "window_to": ("até t [s] (0: agora)", "to t [s] (0: now)"),
    "window_to_hint": ("0: até o instante atual", "0: up to now"),
    "window_set": ("Usar esta janela", "Use this window"),
    "window_now": ("Zerar: medir a partir de agora", "Reset: measure from now"),
    "window_all": ("Desde t = 0", "Since t = 0"),
    "window_bad": ("o fim da janela deve ser maior que o início", "the window must end after it starts"),
    "window_shown": ("Janela: de t = {t0} s até t = {t1} s", "Window: from t = {t0} s to t = {t1} s"),
    "window_gone": ("A janela começa em t = {t} s, que já saiu do registro desta sessão: aperte Reiniciar e meça de novo.",
                    "The window starts at t = {t} s, which has left this session's record: press Reset and measure again."),
    "window_not_yet": ("A simulação ainda não chegou a t = {t} s: deixe rodar.",
                       "The simulation has not reached t = {t} s yet: let it run."),
    "locked_hint": ("🔒 travado nesta etapa do roteiro", "🔒 locked in this worksheet step"),
    "locked": ("travado nesta etapa do roteiro", "locked in this worksheet step"),
    "numbers_hint": ("números separados por ponto e vírgula, ex.: -12; -15; -20 (vazio: o projetado)",
                     "numbers separated by semicolons, e.g. -12; -15; -20 (empty: the designed ones)"),
    "one_number": ("escreva um só número (vazio: o projetado)", "write one number (empty: the designed one)"),
    "ref_none": ("Este laboratório não segue uma referência de posição.", "This lab follows no position reference."),
    "loop_inner": ("malha interna", "inner loop"),
    "loop_outer": ("malha externa", "outer loop"),
    "nyquist": ("Nyquist do controlador f0/2", "controller Nyquist f0/2"),
    # the design report's names of its pole sets and Bode figures (shown in the Projeto tab)
    "name_inner_analog": ("malha interna, contínua (s)", "inner loop, continuous (s)"),
    "name_inner_discrete_z": ("malha interna, digital (z)", "inner loop, digital (z)"),
    "name_outer_analog": ("malha externa, contínua (s)", "outer loop, continuous (s)"),
    "name_closed_loop": ("malha fechada (s)", "closed loop (s)"),
    "name_closed_loop_digital_z": ("malha fechada, digital (z)", "closed loop, digital (z)"),
    "name_observer": ("observador (s)", "observer (s)"),
    "name_observer_digital_z": ("observador, digital (z)", "observer, digital (z)"),
    "name_at_operating_point": ("no ponto de operação (s)", "at the operating point (s)"),
    "name_outer_bode": ("malha externa aberta", "outer open loop"),
    "name_input_loop_bode": ("malha aberta na entrada da planta", "open loop at the plant input"),
    "name_outer_step": ("degrau da malha externa", "outer-loop step"),
    "name_step": ("degrau", "step"),
}


def name_of(key: str, lang: str) -> str:
    """A design report's name (a pole set, a figure) in the student's language; unknown names as they are."""
    return t("name_" + key, lang) if ("name_" + key) in _T else key


def t(key: str, lang: str, **fmt) -> str:
    pt, en = _T.get(key, (key, key))
    text = en if lang == "en" else pt
    return text.format(**fmt) if fmt else text


def lang_from_header(accept_language: str | None) -> str:
    """'pt' unless the browser prefers English (Brazilian classrooms first)."""
    if not accept_language:
        return "pt"
    first = accept_language.split(",")[0].strip().lower()
    return "en" if first.startswith("en") else "pt"
